#include "server/shared_rigs.h"

#include <nettle/sha2.h>

#include <cstddef>
#include <fstream>
#include <iterator>
#include <span>
#include <utility>

#include "core/errors.h"
#include "core/rig_file.h"
#include "proto/wire/live_link_face_packet.h"

namespace facerelay::server {

namespace {

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("read_rig: cannot open " + path.string());
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw IoError("read_rig: cannot read " + path.string());
  return bytes;
}

std::shared_ptr<const SharedRig> compile(const std::string& bytes,
                                         const std::filesystem::path& path) {
  auto rig = std::make_shared<const Rig>(read_rig_bytes(
      std::as_bytes(std::span<const char>(bytes.data(), bytes.size())), path.string()));
  auto shared = std::make_shared<SharedRig>();
  shared->curves = curve_drive_of(rig->rest, rig->shapes, wire::live_link_face_curve_names());
  shared->compiled = std::make_shared<const CompiledRig>(std::move(rig));
  return shared;
}

}  // namespace

SharedRigs::Digest sha256(const std::string& bytes) {
  sha256_ctx context;
  sha256_init(&context);
  sha256_update(&context, bytes.size(), reinterpret_cast<const std::uint8_t*>(bytes.data()));
  SharedRigs::Digest digest;
  sha256_digest(&context, digest.size(), digest.data());
  return digest;
}

std::shared_ptr<const SharedRig> SharedRigs::load(const std::filesystem::path& path) {
  const std::string bytes = read_file(path);
  const Digest digest = sha256(bytes);
  {
    std::lock_guard lock(mutex_);
    if (const auto it = held_.find(digest); it != held_.end()) {
      if (std::shared_ptr<const SharedRig> held = it->second.lock()) {
        ++reused_;
        return held;
      }
    }
  }
  std::shared_ptr<const SharedRig> loaded = compile(bytes, path);
  std::lock_guard lock(mutex_);
  for (auto it = held_.begin(); it != held_.end();) {  // forget the rigs no stage uses
    it = it->second.expired() ? held_.erase(it) : std::next(it);
  }
  std::weak_ptr<const SharedRig>& slot = held_[digest];
  if (std::shared_ptr<const SharedRig> held = slot.lock()) {  // loaded meanwhile
    ++reused_;
    return held;
  }
  slot = loaded;
  return loaded;
}

std::size_t SharedRigs::size() const {
  std::lock_guard lock(mutex_);
  std::size_t n = 0;
  for (const auto& [digest, held] : held_) n += held.expired() ? 0 : 1;
  return n;
}

std::uint64_t SharedRigs::reused() const {
  std::lock_guard lock(mutex_);
  return reused_;
}

}  // namespace facerelay::server
