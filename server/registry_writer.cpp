#include "server/registry_writer.h"

#include <exception>
#include <utility>

#include <spdlog/spdlog.h>
#include <boost/asio/post.hpp>

namespace facerelay::server {

namespace asio = boost::asio;

RegistryWriter::RegistryWriter(const std::filesystem::path& state_directory) {
  if (state_directory.empty()) return;
  rigs_.emplace(state_directory);
  actors_.emplace(state_directory);
}

RegistryWriter::~RegistryWriter() { stop(); }

void RegistryWriter::stop() { thread_.join(); }

void RegistryWriter::run(std::function<void()> work) { asio::post(thread_, std::move(work)); }

void RegistryWriter::write(const std::string& what, const std::function<void()>& action,
                           const Done& done) {
  std::string error;
  try {
    action();
  } catch (const std::exception& e) {
    error = e.what();
    spdlog::error("state directory: {}: {}", what, error);
  }
  if (done) done(error);
}

void RegistryWriter::save_rig(state::v1::RigRecord record, Done done) {
  run([this, record = std::move(record), done = std::move(done)] {
    if (cluster_ && removed_.count(record.rig_id()) == 0)
      write("cluster: rig " + std::to_string(record.rig_id()), [&] { cluster_->save_rig(record); },
            {});
    if (!rigs_ || removed_.count(record.rig_id()) != 0) {
      if (done) done({});
      return;
    }
    write(
        "rig " + std::to_string(record.rig_id()), [&] { rigs_->save(record); }, done);
  });
}

void RegistryWriter::remove_rig(std::uint32_t rig_id, Done done) {
  run([this, rig_id, done = std::move(done)] {
    removed_.insert(rig_id);
    if (cluster_)
      write("cluster: rig " + std::to_string(rig_id), [&] { cluster_->remove_rig(rig_id); }, {});
    if (!rigs_) {
      if (done) done({});
      return;
    }
    write(
        "rig " + std::to_string(rig_id), [&] { rigs_->remove(rig_id); }, done);
  });
}

void RegistryWriter::save_next_rig_id(std::uint32_t next_rig_id) {
  run([this, next_rig_id] {
    if (!rigs_ || next_rig_id <= saved_next_rig_id_) return;
    state::v1::RegistryHeader header;
    header.set_next_rig_id(next_rig_id);
    write("registry.header", [&] { rigs_->save(header); }, {});
    saved_next_rig_id_ = next_rig_id;
  });
}

void RegistryWriter::save_actor(state::v1::ActorRecord record, Done done) {
  run([this, record = std::move(record), done = std::move(done)] {
    if (cluster_)
      write("cluster: actor of source " + std::to_string(record.source_id()),
            [&] { cluster_->save_actor(record); }, {});
    if (!actors_) {
      if (done) done({});
      return;
    }
    write(
        "actor of source " + std::to_string(record.source_id()), [&] { actors_->save(record); },
        done);
  });
}

}  // namespace facerelay::server
