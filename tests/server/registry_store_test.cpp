// Tests of the registry's on-disk store: round trip, and the files a crash or a bad disk
// leaves (corrupt, truncated, a stray temporary file) skipped without losing the rest.

#include "server/registry_store.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include "core/errors.h"

namespace {

namespace fs = std::filesystem;
using facerelay::server::RegistryStore;
using facerelay::server::StoredRegistry;
namespace state = facerelay::state::v1;

class RegistryStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    spdlog::set_level(spdlog::level::off);
    dir_ = fs::path(::testing::TempDir()) /
           ("facerelay_registry_store_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  static state::RigRecord record(std::uint32_t id, const std::string& name) {
    state::RigRecord r;
    r.set_rig_id(id);
    r.set_name(name);
    r.set_rig_file(std::to_string(id) + ".rig");
    r.set_origin("upload");
    return r;
  }

  static std::string contents(const fs::path& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }

  static void overwrite(const fs::path& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  }

  // Stores rigs 1 and 2 with rig files, rig 2 bound and calibrated, header next id 5.
  void store_two(const RegistryStore& store) {
    store.store_rig_file(1, "rig one");
    store.store_rig_file(2, "rig two");
    store.save(record(1, "target_a"));
    state::RigRecord second = record(2, "target_b");
    second.set_source_id(7);
    state::Calibration& calibration = *second.mutable_calibration();
    calibration.set_source_id(7);
    calibration.add_marker_names("a");
    calibration.add_marker_names("b");
    for (float x : {1.0f, 2.0f, 3.0f, -4.0f, 5.5f, 6.0f}) calibration.add_positions(x);
    calibration.set_validity(std::string("\x01\x00", 2));
    store.save(second);
    state::RegistryHeader header;
    header.set_next_rig_id(5);
    store.save(header);
  }

  fs::path dir_;
};

TEST_F(RegistryStoreTest, RoundTripKeepsIdsNamesBindingsAndCalibrations) {
  const RegistryStore store(dir_);
  store_two(store);
  const StoredRegistry loaded = RegistryStore(dir_).load();
  EXPECT_TRUE(loaded.skipped.empty());
  EXPECT_EQ(loaded.next_rig_id, 5u);
  ASSERT_EQ(loaded.rigs.size(), 2u);
  EXPECT_EQ(loaded.rigs[0].rig_id(), 1u);
  EXPECT_EQ(loaded.rigs[0].name(), "target_a");
  EXPECT_FALSE(loaded.rigs[0].has_calibration());
  EXPECT_EQ(loaded.rigs[1].name(), "target_b");
  EXPECT_EQ(loaded.rigs[1].source_id(), 7u);
  ASSERT_TRUE(loaded.rigs[1].has_calibration());
  EXPECT_EQ(loaded.rigs[1].calibration().marker_names_size(), 2);
  EXPECT_EQ(loaded.rigs[1].calibration().positions(3), -4.0f);
  EXPECT_EQ(loaded.rigs[1].calibration().validity(), std::string("\x01\x00", 2));
  EXPECT_EQ(contents(store.rig_file_path(2)), "rig two");
}

TEST_F(RegistryStoreTest, NextIdIsPastTheHighestRecordWithoutAHeader) {
  const RegistryStore store(dir_);
  store_two(store);
  fs::remove(dir_ / "registry.header");
  EXPECT_EQ(store.load().next_rig_id, 3u);
}

TEST_F(RegistryStoreTest, CorruptRecordIsSkippedAndTheRestLoads) {
  const RegistryStore store(dir_);
  store_two(store);
  const fs::path path = dir_ / "rigs" / "2.record";
  std::string bytes = contents(path);
  bytes[bytes.size() - 3] ^= 0x5a;  // one flipped byte in the payload
  overwrite(path, bytes);
  const StoredRegistry loaded = store.load();
  ASSERT_EQ(loaded.rigs.size(), 1u);
  EXPECT_EQ(loaded.rigs[0].name(), "target_a");
  ASSERT_EQ(loaded.skipped.size(), 1u);
  EXPECT_NE(loaded.skipped[0].find("2.record"), std::string::npos) << loaded.skipped[0];
  EXPECT_NE(loaded.skipped[0].find("checksum mismatch"), std::string::npos) << loaded.skipped[0];
}

TEST_F(RegistryStoreTest, TruncatedRecordIsSkippedNotLoadedHalf) {
  const RegistryStore store(dir_);
  store_two(store);
  const fs::path path = dir_ / "rigs" / "2.record";
  const std::string bytes = contents(path);
  // Protobuf alone would parse a payload cut at a field boundary: the frame must not.
  for (std::size_t size : {std::size_t{0}, std::size_t{10}, bytes.size() - 1, bytes.size() / 2}) {
    overwrite(path, bytes.substr(0, size));
    const StoredRegistry loaded = store.load();
    ASSERT_EQ(loaded.rigs.size(), 1u) << size;
    EXPECT_EQ(loaded.rigs[0].rig_id(), 1u);
    ASSERT_EQ(loaded.skipped.size(), 1u);
    EXPECT_NE(loaded.skipped[0].find("truncated"), std::string::npos) << loaded.skipped[0];
  }
}

TEST_F(RegistryStoreTest, GarbageAndMismatchedRecordsAreSkipped) {
  const RegistryStore store(dir_);
  store_two(store);
  overwrite(dir_ / "rigs" / "9.record", "not a record at all");
  store.save(record(3, "no_rig_file"));  // its rig file was never stored
  state::RigRecord wrong = record(1, "impostor");
  fs::copy_file(dir_ / "rigs" / "1.rig", dir_ / "rigs" / "4.rig");
  overwrite(dir_ / "rigs" / "4.record", facerelay::server::framed_record(wrong));
  const StoredRegistry loaded = store.load();
  ASSERT_EQ(loaded.rigs.size(), 2u);
  EXPECT_EQ(loaded.skipped.size(), 3u);
  EXPECT_EQ(loaded.rigs[0].name(), "target_a");
  EXPECT_EQ(loaded.rigs[1].name(), "target_b");
}

TEST_F(RegistryStoreTest, TemporaryFileLeftByACrashIsIgnoredAndRemoved) {
  const RegistryStore store(dir_);
  store_two(store);
  const fs::path stray = dir_ / "rigs" / "3.record.1234-0.tmp";
  overwrite(stray, facerelay::server::framed_record(record(3, "half_written")));
  overwrite(dir_ / "rigs" / "3.rig.1234-1.tmp", "half a rig");
  const StoredRegistry loaded = store.load();
  EXPECT_EQ(loaded.rigs.size(), 2u);
  EXPECT_TRUE(loaded.skipped.empty());
  EXPECT_FALSE(fs::exists(stray));
}

TEST_F(RegistryStoreTest, AtomicWriteReplacesAndLeavesNoTemporaryFile) {
  const RegistryStore store(dir_);
  store.store_rig_file(1, "first");
  store.store_rig_file(1, "second");
  EXPECT_EQ(contents(store.rig_file_path(1)), "second");
  std::size_t files = 0;
  for (const auto& entry : fs::directory_iterator(dir_ / "rigs")) files += entry.is_regular_file();
  EXPECT_EQ(files, 1u);
  fs::remove_all(dir_ / "rigs");  // a write into a folder that is gone fails, naming the file
  try {
    store.save(record(1, "target_a"));
    ADD_FAILURE() << "no exception";
  } catch (const facerelay::IoError& e) {
    EXPECT_NE(std::string(e.what()).find("1.record"), std::string::npos) << e.what();
  }
}

TEST_F(RegistryStoreTest, RemoveDeletesRecordAndRigFile) {
  const RegistryStore store(dir_);
  store_two(store);
  store.remove(1);
  store.remove(8);  // nothing there: no error
  const StoredRegistry loaded = store.load();
  ASSERT_EQ(loaded.rigs.size(), 1u);
  EXPECT_EQ(loaded.rigs[0].rig_id(), 2u);
  EXPECT_FALSE(fs::exists(store.rig_file_path(1)));
}

TEST_F(RegistryStoreTest, CopyRigFileNamesAMissingSource) {
  const RegistryStore store(dir_);
  try {
    store.copy_rig_file(1, dir_ / "nowhere.rig");
    FAIL() << "no exception";
  } catch (const facerelay::IoError& e) {
    EXPECT_NE(std::string(e.what()).find("nowhere.rig"), std::string::npos) << e.what();
  }
}

}  // namespace
