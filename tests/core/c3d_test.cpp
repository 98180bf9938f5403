#include "core/c3d.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "core/errors.h"
#include "test_data.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

// The c3d.org sample: one take in six encodings. Facts checked independently of this
// reader (a throwaway script that decodes the files by hand): 26 points, 450 frames,
// 50 Hz, POINT:UNITS "mm", POINT:SCALE ±0.0833333 (1/12 as a float), 48 labels of which
// 38 are non-empty, 226 samples with residual -1 (all with X = Y = Z = 0) and no other
// all-zero sample; marker 4 (LFT1) is missing in 30 frames, PV2 in 59.
const std::array<const char*, 6> kEncodings = {"pi", "pr", "si", "sr", "vi", "vr"};
constexpr std::size_t kPoints = 26;
constexpr std::size_t kFrames = 450;
constexpr std::size_t kInvalidSamples = 226;
const double kSampleScale = static_cast<double>(1.0f / 12.0f);

bool is_float_encoding(std::size_t e) { return kEncodings[e][1] == 'r'; }

class C3dSample : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    takes_ = new std::vector<Take>;
    for (const char* e : kEncodings) {
      takes_->push_back(read_c3d(test::data_path(std::string("c3d/Eb015") + e + ".c3d")));
    }
  }
  static void TearDownTestSuite() {
    delete takes_;
    takes_ = nullptr;
  }
  static const Take& take(std::size_t e) { return (*takes_)[e]; }

  static std::vector<Take>* takes_;
};

std::vector<Take>* C3dSample::takes_ = nullptr;

/// A path in the temporary directory that no other test (or run) uses.
fs::path temp_file(const std::string& stem) {
  static std::mt19937_64 rng{std::random_device{}()};
  return test::scratch_dir("facerelay_c3d_test") / (stem + "_" + std::to_string(rng()) + ".c3d");
}

std::vector<std::uint8_t> bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_bytes(const fs::path& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

/// The message of the InvalidInputError that read_c3d throws on `path`, or "" if none.
std::string read_error(const fs::path& path) {
  try {
    read_c3d(path);
  } catch (const InvalidInputError& e) {
    return e.what();
  }
  return "";
}

/// A take with float-representable coordinates of every magnitude the tests care about,
/// some markers missing, and names of different lengths.
Take synthetic_take(std::size_t frames) {
  Take take;
  take.rate_hz = 120.0;
  take.units = Units::Centimetres;
  take.marker_names = {"A", "forehead_centre", "a_marker_name_longer_than_thirty_two_chars",
                       "chin"};
  const std::size_t n = take.marker_count();
  for (std::size_t f = 0; f < frames; ++f) {
    take.timestamps_s.push_back(static_cast<double>(f) / take.rate_hz);
    take.timecodes.push_back(std::nullopt);
    take.frame_valid.push_back(1);
    for (std::size_t m = 0; m < n; ++m) {
      const double s = static_cast<double>(f * n + m);
      // Exact in float: eighths below 2^20, and values with a full 24-bit mantissa.
      Eigen::Vector3d p(s / 8.0 - 3.5, -1234.625 + s,
                        static_cast<double>(static_cast<float>(s / 3.0)));
      const bool is_valid = (f + m) % 5 != 0;
      take.positions.push_back(is_valid ? p : Eigen::Vector3d::Constant(std::nan("")));
      take.valid.push_back(is_valid ? 1 : 0);
    }
  }
  return take;
}

// --- The c3d.org sample -------------------------------------------------------------

TEST_F(C3dSample, AllSixEncodingsHaveTheSameShape) {
  for (std::size_t e = 0; e < kEncodings.size(); ++e) {
    SCOPED_TRACE(kEncodings[e]);
    const Take& t = take(e);
    EXPECT_NO_THROW(t.check());
    EXPECT_EQ(t.marker_count(), kPoints);
    EXPECT_EQ(t.frame_count(), kFrames);
    EXPECT_DOUBLE_EQ(t.rate_hz, 50.0);
    EXPECT_EQ(t.units, Units::Millimetres);
    EXPECT_DOUBLE_EQ(t.timestamps_s[0], 0.0);
    EXPECT_DOUBLE_EQ(t.timestamps_s[449], 449.0 / 50.0);
    EXPECT_FALSE(t.timecodes[10].has_value());
  }
}

TEST_F(C3dSample, LabelsMatchAcrossFiles) {
  // POINT:LABELS holds 48 names (38 non-empty) for 26 points: only the first 26 count.
  EXPECT_EQ(take(0).marker_names.front(), "RFT1");
  EXPECT_EQ(take(0).marker_names[22], "PV1");
  EXPECT_EQ(take(0).marker_names.back(), "pv4");
  for (std::size_t e = 1; e < kEncodings.size(); ++e) {
    EXPECT_EQ(take(e).marker_names, take(0).marker_names) << kEncodings[e];
  }
}

TEST_F(C3dSample, InvalidFlagsAreIdenticalAndCounted) {
  for (std::size_t e = 0; e < kEncodings.size(); ++e) {
    SCOPED_TRACE(kEncodings[e]);
    const Take& t = take(e);
    std::size_t invalid = 0;
    for (std::size_t i = 0; i < t.valid.size(); ++i) {
      EXPECT_EQ(t.valid[i], take(0).valid[i]);
      if (t.valid[i] == 0) {
        ++invalid;
        EXPECT_TRUE(std::isnan(t.positions[i].x()));
      }
    }
    EXPECT_EQ(invalid, kInvalidSamples);
    std::size_t lft1_missing = 0;
    std::size_t pv2_missing = 0;
    for (std::size_t f = 0; f < kFrames; ++f) {
      lft1_missing += t.is_valid(f, 3) ? 0 : 1;
      pv2_missing += t.is_valid(f, t.marker_index("PV2")) ? 0 : 1;
    }
    EXPECT_EQ(lft1_missing, 30u);
    EXPECT_EQ(pv2_missing, 59u);
  }
}

TEST_F(C3dSample, CoordinatesAgreeAcrossEncodings) {
  // The first sample, known from the raw words: integer (2983, 2722, 449) steps of 1/12.
  const Eigen::Vector3d steps(2983, 2722, 449);
  for (std::size_t e = 0; e < kEncodings.size(); ++e) {
    SCOPED_TRACE(kEncodings[e]);
    const Eigen::Vector3d p = take(e).position(0, 0);
    if (is_float_encoding(e)) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(p[k], static_cast<double>(static_cast<float>(steps[k] * kSampleScale)));
      }
    } else {
      for (int k = 0; k < 3; ++k) EXPECT_DOUBLE_EQ(p[k], steps[k] * kSampleScale);
    }
  }
  // Same-format files agree exactly; integer and float within one integer step.
  for (std::size_t e = 1; e < kEncodings.size(); ++e) {
    SCOPED_TRACE(kEncodings[e]);
    const bool same_format = is_float_encoding(e) == is_float_encoding(0);
    double worst = 0.0;
    for (std::size_t i = 0; i < take(0).positions.size(); ++i) {
      if (take(0).valid[i] == 0) continue;
      worst = std::max(worst, (take(e).positions[i] - take(0).positions[i]).cwiseAbs().maxCoeff());
    }
    if (same_format) {
      EXPECT_EQ(worst, 0.0);
    } else {
      EXPECT_LE(worst, kSampleScale);
    }
  }
  for (const std::size_t e : {3u, 5u}) {  // sr, vr against pr, bit for bit
    for (std::size_t i = 0; i < take(1).positions.size(); ++i) {
      if (take(1).valid[i] != 0) {
        ASSERT_EQ(take(e).positions[i], take(1).positions[i]);
      }
    }
  }
}

TEST_F(C3dSample, RewrittenSampleReadsBackExactly) {
  for (const auto proc : {C3dProcessor::Intel, C3dProcessor::Dec, C3dProcessor::Mips}) {
    const fs::path path = temp_file("rewrite");
    write_c3d(path, take(1), {.processor = proc, .is_float = true});
    const Take back = read_c3d(path);
    fs::remove(path);
    EXPECT_EQ(back.marker_names, take(1).marker_names);
    EXPECT_EQ(back.valid, take(1).valid);
    for (std::size_t i = 0; i < back.positions.size(); ++i) {
      if (back.valid[i] != 0) {
        ASSERT_EQ(back.positions[i], take(1).positions[i]);
      }
    }
  }
}

// --- Writing and reading back --------------------------------------------------------

TEST(C3dWrite, FloatRoundTripIsExactForEveryProcessor) {
  const Take take = synthetic_take(37);
  for (const auto proc : {C3dProcessor::Intel, C3dProcessor::Dec, C3dProcessor::Mips}) {
    SCOPED_TRACE(static_cast<int>(proc));
    const fs::path path = temp_file("float");
    write_c3d(path, take, {.processor = proc, .is_float = true});
    const std::vector<std::uint8_t> bytes = bytes_of(path);
    const Take back = read_c3d(path);
    fs::remove(path);
    ASSERT_GE(bytes.size(), 1024u);
    EXPECT_EQ(bytes[1], 0x50);
    EXPECT_EQ(bytes[512 + 3], static_cast<std::uint8_t>(proc));
    EXPECT_EQ(bytes.size() % 512, 0u);
    EXPECT_EQ(back.marker_names, take.marker_names);
    EXPECT_EQ(back.units, Units::Centimetres);
    EXPECT_EQ(back.rate_hz, take.rate_hz);
    EXPECT_EQ(back.timestamps_s, take.timestamps_s);
    EXPECT_EQ(back.valid, take.valid);
    for (std::size_t i = 0; i < take.positions.size(); ++i) {
      if (take.valid[i] != 0) {
        ASSERT_EQ(back.positions[i], take.positions[i]) << "sample " << i;
      } else {
        EXPECT_TRUE(std::isnan(back.positions[i].z()));
      }
    }
  }
}

TEST(C3dWrite, IntegerRoundTripIsWithinHalfAStep) {
  const Take take = synthetic_take(23);
  const double scale = 0.1;
  for (const auto proc : {C3dProcessor::Intel, C3dProcessor::Dec, C3dProcessor::Mips}) {
    SCOPED_TRACE(static_cast<int>(proc));
    const fs::path path = temp_file("integer");
    write_c3d(path, take, {.processor = proc, .is_float = false, .integer_scale = scale});
    const Take back = read_c3d(path);
    fs::remove(path);
    EXPECT_EQ(back.marker_names, take.marker_names);
    EXPECT_EQ(back.valid, take.valid);
    double worst = 0.0;
    for (std::size_t i = 0; i < take.positions.size(); ++i) {
      if (take.valid[i] == 0) continue;
      worst = std::max(worst, (back.positions[i] - take.positions[i]).cwiseAbs().maxCoeff());
    }
    // Half a step, plus the float rounding of POINT:SCALE itself times the largest step.
    EXPECT_LE(worst, scale / 2 + 1e-4);
    EXPECT_GT(worst, 0.0);  // 1/3-multiples are not on the 0.1 grid: the test can see rounding
  }
}

TEST(C3dWrite, UnitsAndLabelsSurvive) {
  for (const auto units : {Units::Millimetres, Units::Centimetres, Units::Metres}) {
    Take take = synthetic_take(3);
    take.units = units;
    const fs::path path = temp_file("units");
    write_c3d(path, take,
              {.processor = C3dProcessor::Mips, .is_float = false, .integer_scale = 0.5});
    const Take back = read_c3d(path);
    fs::remove(path);
    EXPECT_EQ(back.units, units);
    EXPECT_EQ(back.marker_names, take.marker_names);
    EXPECT_EQ(back.frame_count(), 3u);
  }
}

TEST(C3dWrite, ManyMarkersContinueInLabels2) {
  Take take;
  take.rate_hz = 30.0;
  for (int m = 0; m < 300; ++m) take.marker_names.push_back("marker_" + std::to_string(m));
  for (std::size_t f = 0; f < 2; ++f) {
    take.timestamps_s.push_back(static_cast<double>(f) / take.rate_hz);
    take.timecodes.push_back(std::nullopt);
    take.frame_valid.push_back(1);
    for (int m = 0; m < 300; ++m) {
      take.positions.emplace_back(m, -m, 0.5 * static_cast<double>(f));
      take.valid.push_back(1);
    }
  }
  const fs::path path = temp_file("many");
  write_c3d(path, take, {.processor = C3dProcessor::Dec});
  const Take back = read_c3d(path);
  fs::remove(path);
  EXPECT_EQ(back.marker_names, take.marker_names);
  EXPECT_EQ(back.positions, take.positions);
}

TEST(C3dWrite, RejectsWhatCannotBeWritten) {
  Take take = synthetic_take(2);
  const fs::path path = temp_file("reject");
  take.marker_names[0] = std::string(256, 'x');
  EXPECT_THROW(write_c3d(path, take), InvalidInputError);
  take.marker_names[0] = std::string(255, 'x');
  EXPECT_NO_THROW(write_c3d(path, take));
  EXPECT_EQ(read_c3d(path).marker_names[0], std::string(255, 'x'));

  Take big = synthetic_take(2);
  big.positions[1] = Eigen::Vector3d(4000.0, 0.0, 0.0);  // 40000 steps of 0.1
  EXPECT_THROW(write_c3d(path, big, {.is_float = false, .integer_scale = 0.1}), InvalidInputError);

  Take empty;
  empty.rate_hz = 60.0;
  EXPECT_THROW(write_c3d(path, empty), InvalidInputError);
  fs::remove(path);
}

// --- Broken files ---------------------------------------------------------------------

class C3dBroken : public ::testing::Test {
 protected:
  void SetUp() override { bytes_ = bytes_of(test::data_path("c3d/Eb015pi.c3d")); }
  void TearDown() override { fs::remove(path_); }
  /// Writes the (edited) sample and returns read_c3d's error message.
  std::string error() {
    write_bytes(path_, bytes_);
    return read_error(path_);
  }

  std::vector<std::uint8_t> bytes_;
  fs::path path_ = temp_file("broken");
};

TEST_F(C3dBroken, UnchangedCopyReads) { EXPECT_EQ(error(), ""); }

TEST_F(C3dBroken, TruncatedDataSection) {
  bytes_.resize(100000);
  const std::string message = error();
  EXPECT_NE(message.find("truncated data section"), std::string::npos) << message;
  EXPECT_NE(message.find(path_.filename().string()), std::string::npos) << message;
}

TEST_F(C3dBroken, TruncatedParameterSection) {
  bytes_.resize(2000);
  const std::string message = error();
  EXPECT_NE(message.find("truncated parameter section"), std::string::npos) << message;
}

TEST_F(C3dBroken, TruncatedHeader) {
  bytes_.resize(300);
  EXPECT_NE(error().find("truncated header"), std::string::npos);
}

TEST_F(C3dBroken, BadKeyByte) {
  bytes_[1] = 0x51;
  const std::string message = error();
  EXPECT_NE(message.find("key byte is 0x51"), std::string::npos) << message;
  EXPECT_NE(message.find(path_.filename().string()), std::string::npos) << message;
}

TEST_F(C3dBroken, BadProcessorByte) {
  bytes_[512 + 3] = 99;
  EXPECT_NE(error().find("unknown processor type 99"), std::string::npos);
}

TEST_F(C3dBroken, ParameterSectionPastEndOfFile) {
  bytes_[0] = 250;  // block 250 starts at byte 127488
  bytes_.resize(100000);
  EXPECT_NE(error().find("past the end of the file"), std::string::npos);
}

TEST_F(C3dBroken, PointCountDisagreesWithHeader) {
  bytes_[2] = 27;  // header word 2, Intel order: 27 points, POINT:USED says 26
  EXPECT_NE(error().find("POINT:USED says 26"), std::string::npos);
}

TEST_F(C3dBroken, ScaleSignDisagreesWithHeader) {
  bytes_[15] |= 0x80;  // header scale factor (Intel float, words 7-8) made negative
  EXPECT_NE(error().find("disagree on integer or float data"), std::string::npos);
}

TEST_F(C3dBroken, UnknownUnitsAreNamed) {
  // POINT:UNITS is stored as name "UNITS", offset (2 bytes), type -1, one dimension (4),
  // then "mm  ". ANALOG:UNITS shares the name, so look for the one holding "mm  ".
  const std::string name = "UNITS";
  const std::string value = "mm  ";
  auto at = bytes_.begin() + 512;
  while (true) {
    at = std::search(at, bytes_.end(), name.begin(), name.end());
    ASSERT_NE(at, bytes_.end());
    at += static_cast<std::ptrdiff_t>(name.size() + 2 + 3);
    if (std::equal(value.begin(), value.end(), at)) break;
  }
  at[0] = 'f';
  at[1] = 't';
  EXPECT_NE(error().find("unknown POINT:UNITS 'ft'"), std::string::npos);
}

TEST(C3dRead, MissingFileIsAnIoError) { EXPECT_THROW(read_c3d(temp_file("missing")), IoError); }

}  // namespace
}  // namespace facerelay
