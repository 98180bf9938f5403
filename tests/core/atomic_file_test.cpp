#include "core/atomic_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <string_view>
#include <utility>

#include "core/errors.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

std::span<const std::byte> bytes_of(std::string_view text) {
  return std::as_bytes(std::span(text.data(), text.size()));
}

class AtomicFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("facerelay_atomic_file_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static std::string contents(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }
  /// The regular files of the folder.
  std::size_t file_count() const {
    std::size_t n = 0;
    for (const auto& entry : fs::directory_iterator(dir_)) n += entry.is_regular_file();
    return n;
  }

  fs::path dir_;
};

TEST_F(AtomicFileTest, WriteReplacesTheFileAndLeavesNoTemporary) {
  const fs::path path = dir_ / "a.bin";
  write_file_atomically(path, std::string_view("old"));
  write_file_atomically(path, std::string_view("new bytes"));
  EXPECT_EQ(contents(path), "new bytes");
  EXPECT_EQ(file_count(), 1u);
  write_file_atomically(path, std::string_view());
  EXPECT_EQ(fs::file_size(path), 0u);
}

TEST_F(AtomicFileTest, MissingFolderIsAnIoErrorNamingTheFile) {
  const fs::path path = dir_ / "gone" / "a.bin";
  try {
    write_file_atomically(path, std::string_view("x"));
    FAIL() << "no exception";
  } catch (const IoError& e) {
    const std::string message = e.what();
    EXPECT_NE(message.find(path.string()), std::string::npos) << message;
    EXPECT_NE(message.find("create"), std::string::npos) << message;
  }
  EXPECT_FALSE(fs::exists(path));
}

TEST_F(AtomicFileTest, StepsAreInvisibleUntilCommitAndTheHeaderCanBePatched) {
  const fs::path path = dir_ / "stream.bin";
  write_file_atomically(path, std::string_view("previous"));
  {
    AtomicFile file(path);
    file.write(bytes_of("0000"));
    file.write(bytes_of("body"));
    EXPECT_EQ(file.size(), 8u);
    file.write_at(0, bytes_of("HEAD"));
    EXPECT_EQ(file.size(), 8u);
    EXPECT_EQ(contents(path), "previous");  // not in place yet
    EXPECT_EQ(file_count(), 2u);            // the target and the temporary file
    file.commit();
    EXPECT_THROW(file.write(bytes_of("late")), IoError);
  }
  EXPECT_EQ(contents(path), "HEADbody");
  EXPECT_EQ(file_count(), 1u);
}

TEST_F(AtomicFileTest, UncommittedFileLeavesTheTargetAsItWas) {
  const fs::path path = dir_ / "kept.bin";
  write_file_atomically(path, std::string_view("kept"));
  {
    AtomicFile file(path);
    file.write(bytes_of("abandoned"));
    AtomicFile moved = std::move(file);  // the moved-to object owns the temporary file
    EXPECT_THROW(file.write(bytes_of("x")), IoError);  // NOLINT(bugprone-use-after-move)
    EXPECT_EQ(moved.size(), 9u);
  }
  EXPECT_EQ(contents(path), "kept");
  EXPECT_EQ(file_count(), 1u);
  { AtomicFile never(dir_ / "never.bin"); }
  EXPECT_FALSE(fs::exists(dir_ / "never.bin"));
  EXPECT_EQ(file_count(), 1u);
}

TEST_F(AtomicFileTest, PatchBeyondTheWrittenBytesIsRefused) {
  AtomicFile file(dir_ / "short.bin");
  file.write(bytes_of("abc"));
  EXPECT_THROW(file.write_at(2, bytes_of("xy")), IoError);
  EXPECT_NO_THROW(file.write_at(1, bytes_of("xy")));
  file.commit();
  EXPECT_EQ(contents(dir_ / "short.bin"), "axy");
}

}  // namespace
}  // namespace facerelay
