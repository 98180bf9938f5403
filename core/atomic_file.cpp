#include "core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <string>
#include <system_error>
#include <utility>

#include "core/errors.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void throw_io_error(const fs::path& path, const std::string& step, int error) {
  throw IoError("cannot write '" + path.string() + "' atomically: " + step + ": " +
                std::strerror(error));
}

/// Writes all of `bytes` at `offset` (pwrite), retrying short writes and EINTR.
/// Returns 0 or the errno of the failure.
int write_all_at(int fd, std::span<const std::byte> bytes, std::uint64_t offset) {
  std::size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::pwrite(fd, bytes.data() + written, bytes.size() - written,
                               static_cast<off_t>(offset + written));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno;
    written += static_cast<std::size_t>(n);
  }
  return 0;
}

}  // namespace

AtomicFile::AtomicFile(fs::path path) : path_(std::move(path)) {
  // Unique within the process by the counter, across processes by the pid; a name left
  // by a crashed process of the same pid is skipped (O_EXCL).
  static std::atomic<std::uint64_t> counter{0};
  const fs::path folder = path_.parent_path().empty() ? fs::path(".") : path_.parent_path();
  for (int attempt = 0; attempt < 100; ++attempt) {
    temporary_ = folder / (path_.filename().string() + "." + std::to_string(::getpid()) + "-" +
                           std::to_string(counter.fetch_add(1)) + ".tmp");
    fd_ = ::open(temporary_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd_ >= 0) return;
    if (errno != EEXIST) break;
  }
  throw_io_error(path_, "create the temporary file '" + temporary_.string() + "'", errno);
}

AtomicFile::~AtomicFile() {
  if (fd_ < 0) return;
  ::close(fd_);
  ::unlink(temporary_.c_str());
}

AtomicFile::AtomicFile(AtomicFile&& other) noexcept
    : path_(std::move(other.path_)),
      temporary_(std::move(other.temporary_)),
      fd_(std::exchange(other.fd_, -1)),
      size_(std::exchange(other.size_, 0)) {}

AtomicFile& AtomicFile::operator=(AtomicFile&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) {
      ::close(fd_);
      ::unlink(temporary_.c_str());
    }
    path_ = std::move(other.path_);
    temporary_ = std::move(other.temporary_);
    fd_ = std::exchange(other.fd_, -1);
    size_ = std::exchange(other.size_, 0);
  }
  return *this;
}

void AtomicFile::check_open(const char* step) const {
  if (fd_ < 0) {
    throw IoError("cannot write '" + path_.string() + "' atomically: " + step +
                  ": the file is no longer open (committed, failed or moved from)");
  }
}

void AtomicFile::fail(const std::string& step, int error) {
  ::close(fd_);
  fd_ = -1;
  ::unlink(temporary_.c_str());
  throw_io_error(path_, step, error);
}

void AtomicFile::write(std::span<const std::byte> bytes) {
  check_open("write");
  if (const int error = write_all_at(fd_, bytes, size_)) fail("write", error);
  size_ += bytes.size();
}

void AtomicFile::write_at(std::uint64_t offset, std::span<const std::byte> bytes) {
  check_open("write");
  if (offset > size_ || bytes.size() > size_ - offset) {
    throw IoError("cannot write '" + path_.string() + "' atomically: write: bytes " +
                  std::to_string(offset) + " to " + std::to_string(offset + bytes.size()) +
                  " are beyond the " + std::to_string(size_) + " written");
  }
  if (const int error = write_all_at(fd_, bytes, offset)) fail("write", error);
}

void AtomicFile::commit() {
  check_open("commit");
  if (::fsync(fd_) != 0) fail("fsync", errno);
  const int fd = std::exchange(fd_, -1);
  if (::close(fd) != 0) {
    const int error = errno;
    ::unlink(temporary_.c_str());
    throw_io_error(path_, "close", error);
  }
  if (::rename(temporary_.c_str(), path_.c_str()) != 0) {
    const int error = errno;
    ::unlink(temporary_.c_str());
    throw_io_error(path_, "rename", error);
  }
  // The rename is an entry of the folder: flushing the folder makes it durable.
  const fs::path folder = path_.parent_path().empty() ? fs::path(".") : path_.parent_path();
  const int dir = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir < 0) throw_io_error(path_, "open the folder to fsync it", errno);
  const int synced = ::fsync(dir);
  const int error = errno;
  ::close(dir);
  if (synced != 0) throw_io_error(path_, "fsync of the folder", error);
}

void write_file_atomically(const fs::path& path, std::span<const std::byte> bytes) {
  AtomicFile file(path);
  file.write(bytes);
  file.commit();
}

void write_file_atomically(const fs::path& path, std::string_view bytes) {
  write_file_atomically(path, std::as_bytes(std::span(bytes.data(), bytes.size())));
}

}  // namespace facerelay
