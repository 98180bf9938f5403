#include "server/rig_file_access.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <system_error>
#include <utility>
#include <vector>

#include "core/errors.h"

namespace facerelay::server {

namespace fs = std::filesystem;

namespace {

std::string system_reason(int error) { return std::generic_category().message(error); }

// True when `path` is `folder` or lies below it (both canonical).
bool is_inside(const fs::path& path, const fs::path& folder) {
  auto p = path.begin();
  for (auto f = folder.begin(); f != folder.end(); ++f, ++p) {
    if (f->empty()) continue;  // a trailing separator
    if (p == path.end() || *p != *f) return false;
  }
  return true;
}

bool read_fully(int fd, char* out, std::size_t size, std::uint64_t offset, std::size_t& got) {
  got = 0;
  while (got < size) {
    const ssize_t n = ::pread(fd, out + got, size - got, static_cast<off_t>(offset + got));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return false;
    if (n == 0) break;
    got += static_cast<std::size_t>(n);
  }
  return true;
}

}  // namespace

OpenedRigFile::~OpenedRigFile() {
  if (fd_ >= 0) ::close(fd_);
}

OpenedRigFile::OpenedRigFile(OpenedRigFile&& other) noexcept
    : fd_(std::exchange(other.fd_, -1)),
      size_(other.size_),
      error_(std::move(other.error_)),
      is_not_found_(other.is_not_found_) {}

OpenedRigFile open_rig_file(const fs::path& rig_directory, const std::string& rig_path,
                            std::uint64_t max_size, const RigFileCheck& check) {
  OpenedRigFile file;
  const std::string named = "'" + rig_path + "'";
  const auto not_found = [&] {
    file.error_ = "no rig file " + named + " in the rig directory";
    file.is_not_found_ = true;
    return std::move(file);
  };
  if (rig_path.empty() || rig_path.find('\0') != std::string::npos) return not_found();
  std::error_code ec;
  const fs::path directory = fs::canonical(rig_directory, ec);
  if (ec) return not_found();
  const fs::path joined = directory / fs::path(rig_path);
  const fs::path resolved = fs::canonical(joined, ec);  // every symlink resolved
  if (ec || !is_inside(resolved, directory) || resolved == directory) return not_found();

  const int fd = ::open(resolved.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return not_found();
  file.fd_ = fd;
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(std::exchange(file.fd_, -1));
    return not_found();
  }
  file.size_ = static_cast<std::uint64_t>(st.st_size);
  if (file.size_ > max_size) {
    ::close(std::exchange(file.fd_, -1));
    file.error_ = "the rig file " + named + " has " + std::to_string(file.size_) +
                  " bytes, more than max_rig_file_size " + std::to_string(max_size);
    return file;
  }
  if (check) {
    std::string head(kRigFileCheckSize, '\0');
    std::size_t got = 0;
    if (!read_fully(fd, head.data(), head.size(), 0, got)) {
      ::close(std::exchange(file.fd_, -1));
      file.error_ = "the rig file " + named + " cannot be read";
      return file;
    }
    head.resize(got);
    if (const std::string why = check(head); !why.empty()) {
      ::close(std::exchange(file.fd_, -1));
      file.error_ = named + " is not a rig file: " + why;
      return file;
    }
  }
  return file;
}

StagedRigFile::StagedRigFile(const fs::path& folder, const std::string& prefix) {
  std::string pattern = (folder / (prefix + ".XXXXXX.tmp")).string();
  std::vector<char> name(pattern.begin(), pattern.end());
  name.push_back('\0');
  fd_ = ::mkstemps(name.data(), 4);  // O_EXCL, mode 0600
  if (fd_ < 0) {
    throw IoError("cannot stage the rig file " + prefix + ": " + system_reason(errno));
  }
  path_ = name.data();
}

StagedRigFile::~StagedRigFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!is_committed_ && !path_.empty()) ::unlink(path_.c_str());
}

void StagedRigFile::write(std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) throw IoError("cannot stage the rig file: write: " + system_reason(errno));
    bytes.remove_prefix(static_cast<std::size_t>(n));
  }
}

void StagedRigFile::copy_from(int fd, std::uint64_t size) {
  std::vector<char> buffer(1u << 20);
  std::uint64_t offset = 0;
  while (offset < size) {
    const std::size_t want =
        static_cast<std::size_t>(std::min<std::uint64_t>(buffer.size(), size - offset));
    std::size_t got = 0;
    if (!read_fully(fd, buffer.data(), want, offset, got)) {
      throw IoError("cannot read the rig file: " + system_reason(errno));
    }
    if (got == 0) throw IoError("the rig file became shorter while it was copied");
    write(std::string_view(buffer.data(), got));
    offset += got;
  }
}

void StagedRigFile::finish() {
  if (fd_ < 0) return;
  if (::fsync(fd_) != 0) throw IoError("cannot stage the rig file: fsync: " + system_reason(errno));
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) throw IoError("cannot stage the rig file: close: " + system_reason(errno));
}

void StagedRigFile::commit(const fs::path& target) {
  finish();
  if (::rename(path_.c_str(), target.c_str()) != 0) {
    throw IoError("cannot store the rig file: rename: " + system_reason(errno));
  }
  is_committed_ = true;
  const int folder = ::open(target.parent_path().c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (folder >= 0) {
    ::fsync(folder);
    ::close(folder);
  }
}

std::string redacted(std::string text, const fs::path& path, std::string_view label) {
  const std::string needle = path.string();
  if (needle.empty()) return text;
  const std::string replacement = "<" + std::string(label) + ">";
  for (std::size_t at = text.find(needle); at != std::string::npos;
       at = text.find(needle, at + replacement.size())) {
    text.replace(at, needle.size(), replacement);
  }
  return text;
}

}  // namespace facerelay::server
