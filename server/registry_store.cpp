#include "server/registry_store.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <set>
#include <span>
#include <sstream>
#include <string>
#include <system_error>

#include <spdlog/spdlog.h>

#include "core/crc32.h"
#include "core/errors.h"

namespace facerelay::server {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kMagic = "FRST";
constexpr std::uint32_t kVersion = 1;
constexpr std::size_t kHeaderSize = 16;
constexpr std::string_view kTempSuffix = ".tmp";  // AtomicFile's temporary files
constexpr std::string_view kRecordSuffix = ".record";
constexpr std::string_view kRigSuffix = ".rig";
constexpr std::string_view kHeaderName = "registry.header";

std::string system_reason() { return std::strerror(errno); }

void append_u32(std::string& out, std::uint32_t value) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<char>((value >> (8 * i)) & 0xffu));
}

std::uint32_t read_u32(std::string_view bytes, std::size_t at) {
  std::uint32_t value = 0;
  for (int i = 0; i < 4; ++i) {
    value |= static_cast<std::uint32_t>(static_cast<unsigned char>(bytes[at + i])) << (8 * i);
  }
  return value;
}

std::uint32_t checksum(std::string_view bytes) {
  return crc32(
      std::span<const std::byte>(reinterpret_cast<const std::byte*>(bytes.data()), bytes.size()));
}

std::string read_whole_file(const fs::path& path, std::string& error) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    error = "cannot open: " + system_reason();
    return {};
  }
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) error = "cannot read: " + system_reason();
  return bytes;
}

bool has_suffix(const std::string& name, std::string_view suffix) {
  return name.size() >= suffix.size() &&
         name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// "12" -> 12; anything else (empty, signs, letters, overflow) -> 0, which no rig uses.
std::uint32_t parse_rig_id(const std::string& stem) {
  if (stem.empty() || stem.size() > 9) return 0;
  std::uint32_t id = 0;
  for (char c : stem) {
    if (c < '0' || c > '9') return 0;
    id = 10 * id + static_cast<std::uint32_t>(c - '0');
  }
  return id;
}

}  // namespace

std::string framed_record(const google::protobuf::MessageLite& message) {
  const std::string payload = message.SerializeAsString();
  std::string out(kMagic);
  append_u32(out, kVersion);
  append_u32(out, static_cast<std::uint32_t>(payload.size()));
  append_u32(out, checksum(payload));
  out += payload;
  return out;
}

std::string parse_framed_record(std::string_view bytes, google::protobuf::MessageLite& message) {
  if (bytes.size() < kHeaderSize) {
    return "truncated: " + std::to_string(bytes.size()) + " bytes, shorter than the " +
           std::to_string(kHeaderSize) + "-byte header";
  }
  if (bytes.substr(0, 4) != kMagic) return "bad magic (not a facerelay state record)";
  if (const std::uint32_t version = read_u32(bytes, 4); version != kVersion) {
    return "unsupported version " + std::to_string(version);
  }
  const std::size_t size = read_u32(bytes, 8);
  if (bytes.size() != kHeaderSize + size) {
    return (bytes.size() < kHeaderSize + size ? "truncated: " : "trailing bytes: ") +
           std::to_string(bytes.size()) + " bytes, the header announces " +
           std::to_string(kHeaderSize + size);
  }
  const std::string_view payload = bytes.substr(kHeaderSize);
  if (checksum(payload) != read_u32(bytes, 12)) return "checksum mismatch";
  if (!message.ParseFromArray(payload.data(), static_cast<int>(payload.size()))) {
    return "the payload is not a " + message.GetTypeName();
  }
  return {};
}

RegistryStore::RegistryStore(fs::path directory)
    : directory_(std::move(directory)), rigs_directory_(directory_ / "rigs") {
  std::error_code ec;
  fs::create_directories(rigs_directory_, ec);
  if (ec) {
    throw IoError("RegistryStore: cannot create '" + rigs_directory_.string() +
                  "': " + ec.message());
  }
}

fs::path RegistryStore::rig_file_path(std::uint32_t rig_id) const {
  return rigs_directory_ / (std::to_string(rig_id) + ".rig");
}

void RegistryStore::store_rig_file(std::uint32_t rig_id, std::string_view bytes) const {
  write_file_atomically(rig_file_path(rig_id), bytes);
}

void RegistryStore::copy_rig_file(std::uint32_t rig_id, const fs::path& from) const {
  std::string error;
  const std::string bytes = read_whole_file(from, error);
  if (!error.empty()) {
    throw IoError("RegistryStore::copy_rig_file: '" + from.string() + "': " + error);
  }
  store_rig_file(rig_id, bytes);
}

void RegistryStore::save(const state::v1::RigRecord& record) const {
  write_file_atomically(rigs_directory_ / (std::to_string(record.rig_id()) + ".record"),
                        framed_record(record));
}

void RegistryStore::save(const state::v1::RegistryHeader& header) const {
  write_file_atomically(directory_ / kHeaderName, framed_record(header));
}

void RegistryStore::remove(std::uint32_t rig_id) const {
  for (const fs::path& path :
       {rigs_directory_ / (std::to_string(rig_id) + ".record"), rig_file_path(rig_id)}) {
    std::error_code ec;
    fs::remove(path, ec);
    if (ec) {
      throw IoError("RegistryStore::remove: '" + path.string() + "': " + ec.message());
    }
  }
}

StoredRegistry RegistryStore::load() const {
  StoredRegistry registry;
  const auto skip = [&](const fs::path& path, const std::string& reason) {
    spdlog::error("state directory '{}': skipping '{}': {}", directory_.string(), path.string(),
                  reason);
    registry.skipped.push_back(fs::relative(path, directory_).string() + ": " + reason);
  };

  const fs::path header_path = directory_ / kHeaderName;
  std::error_code ec;
  if (fs::exists(header_path, ec)) {
    std::string error;
    const std::string bytes = read_whole_file(header_path, error);
    state::v1::RegistryHeader header;
    if (error.empty()) error = parse_framed_record(bytes, header);
    if (error.empty()) {
      registry.next_rig_id = std::max<std::uint32_t>(header.next_rig_id(), 1);
    } else {
      skip(header_path, error);
    }
  }

  std::vector<fs::path> records;
  for (fs::directory_iterator it(rigs_directory_, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::path& path = it->path();
    const std::string name = path.filename().string();
    if (has_suffix(name, kTempSuffix)) {
      spdlog::warn("state directory '{}': removing '{}', left by an interrupted write",
                   directory_.string(), path.string());
      std::error_code ignored;
      fs::remove(path, ignored);
    } else if (has_suffix(name, kRecordSuffix)) {
      records.push_back(path);
    }
  }
  if (ec) skip(rigs_directory_, "cannot list: " + ec.message());
  // The header may be stale or missing; temporary files beside it are stray too.
  for (fs::directory_iterator it(directory_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (it->is_regular_file() && has_suffix(name, kTempSuffix)) {
      std::error_code ignored;
      fs::remove(it->path(), ignored);
    }
  }

  for (const fs::path& path : records) {
    const std::uint32_t file_id = parse_rig_id(path.stem().string());
    if (file_id == 0) {
      skip(path, "the file name is not <rig id>.record");
      continue;
    }
    std::string error;
    const std::string bytes = read_whole_file(path, error);
    state::v1::RigRecord record;
    if (error.empty()) error = parse_framed_record(bytes, record);
    if (error.empty() && record.rig_id() != file_id) {
      error = "names rig " + std::to_string(record.rig_id()) + ", not " + std::to_string(file_id);
    }
    if (error.empty() && record.name().empty()) error = "the rig has no name";
    if (error.empty() && (record.rig_file().empty() ||
                          fs::path(record.rig_file()).filename() != fs::path(record.rig_file()))) {
      error = "bad rig file name '" + record.rig_file() + "'";
    }
    if (error.empty() && !fs::is_regular_file(rigs_directory_ / record.rig_file(), ec)) {
      error = "its rig file '" + (rigs_directory_ / record.rig_file()).string() + "' is missing";
    }
    if (!error.empty()) {
      skip(path, error);
      continue;
    }
    registry.next_rig_id = std::max(registry.next_rig_id, record.rig_id() + 1);
    registry.rigs.push_back(std::move(record));
  }
  // Rig files without a record file (a registration killed between storing the file and
  // saving its record) belong to nothing: removed. One whose record is corrupt stays,
  // for whoever repairs the record.
  std::set<std::string> recorded;
  for (const fs::path& path : records) recorded.insert(path.stem().string());
  for (fs::directory_iterator it(rigs_directory_, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::path& path = it->path();
    if (path.extension() != kRigSuffix || recorded.count(path.stem().string()) != 0) continue;
    spdlog::warn("state directory: removing 'rigs/{}', a rig file without a record",
                 path.filename().string());
    std::error_code ignored;
    fs::remove(path, ignored);
  }

  std::sort(registry.rigs.begin(), registry.rigs.end(),
            [](const auto& a, const auto& b) { return a.rig_id() < b.rig_id(); });
  return registry;
}

}  // namespace facerelay::server
