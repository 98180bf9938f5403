#include "core/trc.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "core/errors.h"
#include "test_data.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

fs::path scratch_dir() { return test::scratch_dir("facerelay_trc_test"); }

fs::path write_text(const std::string& name, const std::string& content) {
  const fs::path path = scratch_dir() / name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}

// A two-marker TRC ("A", "B") with the given Units, NumFrames and data rows; `eol` is
// the line end ("\n" or "\r\n").
std::string small_trc(const std::string& units, int num_frames,
                      const std::vector<std::string>& rows, const std::string& eol = "\n") {
  std::string s = "PathFileType\t4\t(X/Y/Z)\tsmall.trc" + eol +
                  "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
                  "OrigDataStartFrame\tOrigNumFrames" +
                  eol + "100\t100\t" + std::to_string(num_frames) + "\t2\t" + units + "\t100\t1\t" +
                  std::to_string(num_frames) + eol + "Frame#\tTime\tA\t\t\tB\t\t" + eol +
                  "\t\tX1\tY1\tZ1\tX2\tY2\tZ2" + eol + eol;
  for (const auto& r : rows) s += r + eol;
  return s;
}

const std::vector<std::string> kGoodRows = {
    "1\t0.00\t1.5\t2.5\t3.5\t4\t5\t6",
    "2\t0.01\t1.6\t2.6\t3.6\t\t\t",
    "3\t0.02\t1.7\t2.7\t3.7\t4.2\t5.2\t6.2",
};

// The InvalidInputError message of reading `path`, or "" when it does not throw one.
std::string read_error(const fs::path& path) {
  try {
    read_trc(path);
  } catch (const InvalidInputError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

void expect_same_takes(const Take& a, const Take& b) {
  EXPECT_EQ(a.rate_hz, b.rate_hz);
  EXPECT_EQ(a.units, b.units);
  EXPECT_EQ(a.marker_names, b.marker_names);
  EXPECT_EQ(a.timestamps_s, b.timestamps_s);
  EXPECT_EQ(a.frame_valid, b.frame_valid);
  ASSERT_EQ(a.positions.size(), b.positions.size());
  EXPECT_EQ(a.valid, b.valid);
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < a.positions.size(); ++i) {
    if (a.valid[i] && a.positions[i] != b.positions[i]) ++mismatches;
    if (!a.valid[i] && !b.positions[i].array().isNaN().all()) ++mismatches;
  }
  EXPECT_EQ(mismatches, 0u);
}

// The four optical takes, read once. Frame counts from `wc -l` minus the 6 header
// lines (1596, 1505, 908, 968 lines), equal to each header's NumFrames.
struct OpticalTake {
  const char* file;
  std::size_t frames;
};
constexpr OpticalTake kOptical[] = {
    {"takes/optical/animface_jaw.trc", 1590},
    {"takes/optical/animface_cheeks.trc", 1499},
    {"takes/optical/animface_eyebrows.trc", 902},
    {"takes/optical/animface_nose.trc", 962},
};

const Take& optical(const char* file) {
  static std::map<std::string, Take> takes;
  auto it = takes.find(file);
  if (it == takes.end()) it = takes.emplace(file, read_trc(test::data_path(file))).first;
  return it->second;
}

TEST(Trc, ReadsEveryOpticalTake) {
  for (const auto& t : kOptical) {
    SCOPED_TRACE(t.file);
    const Take& take = optical(t.file);
    EXPECT_NO_THROW(take.check());
    EXPECT_EQ(take.frame_count(), t.frames);
    EXPECT_EQ(take.marker_count(), 41u);
    EXPECT_EQ(take.rate_hz, 60.0);
    EXPECT_EQ(take.units, Units::Centimetres);
    EXPECT_TRUE(take.channel_names.empty());
    EXPECT_EQ(take.marker_names.front(), "Chin");
    EXPECT_EQ(take.marker_names.back(), "Reyebrow_Outside");
    std::size_t invalid = 0;
    for (auto v : take.valid) invalid += v == 0;
    EXPECT_EQ(invalid, 0u);  // these takes have no empty fields (grep finds no "\t\t")
    // Time column: frame / 60 written with 5 decimals.
    double worst = 0.0;
    for (std::size_t f = 0; f < take.frame_count(); ++f) {
      worst = std::max(worst, std::abs(take.timestamps_s[f] - f / 60.0));
    }
    EXPECT_LE(worst, 0.5e-5);
    EXPECT_FALSE(take.timecodes.front().has_value());
  }
}

TEST(Trc, JawValuesMatchTheFile) {
  const Take& take = optical("takes/optical/animface_jaw.trc");
  // Frame 1 starts "1  0.00000  14.47620  65.54215  3.96000  17.79690  66.39689  2.35801".
  EXPECT_EQ(take.position(0, 0), Eigen::Vector3d(14.47620, 65.54215, 3.96000));
  EXPECT_EQ(take.position(0, 1), Eigen::Vector3d(17.79690, 66.39689, 2.35801));
  EXPECT_EQ(take.marker_names[1], "Chin_L1");
  // The last row is "1590  26.48333  14.57782  65.33505  3.77740 ...".
  EXPECT_EQ(take.timestamps_s.back(), 26.48333);
  EXPECT_EQ(take.position(1589, 0), Eigen::Vector3d(14.57782, 65.33505, 3.77740));
}

TEST(Trc, RoundTripOfARealTakeIsExact) {
  const Take& take = optical("takes/optical/animface_nose.trc");
  const fs::path path = scratch_dir() / "nose_copy.trc";
  write_trc(path, take);
  expect_same_takes(take, read_trc(path));
}

TEST(Trc, RoundTripKeepsMissingMarkersAndAwkwardValues) {
  Take take;
  take.rate_hz = 120.0;
  take.units = Units::Millimetres;
  take.marker_names = {"a", "b", "c"};
  const int frames = 4;
  const double q = std::numeric_limits<double>::quiet_NaN();
  for (int f = 0; f < frames; ++f) {
    take.timestamps_s.push_back(f / 120.0);
    take.timecodes.emplace_back();
    take.frame_valid.push_back(f == 3 ? 0 : 1);
    take.positions.emplace_back(1.0 / 3.0 + f, -1e-7, 12345.678901234567);
    take.positions.emplace_back(f == 1 ? Eigen::Vector3d(q, q, q)
                                       : Eigen::Vector3d(0.0, -0.0, 5e-300));
    take.positions.emplace_back(-2.0 / 7.0, 1e15, std::nextafter(1.0, 2.0));
    take.valid.insert(take.valid.end(), {1, static_cast<std::uint8_t>(f == 1 ? 0 : 1), 1});
  }
  const fs::path path = scratch_dir() / "synthetic.trc";
  write_trc(path, take);
  const Take back = read_trc(path);

  // A lost frame comes back as a frame whose markers are all missing.
  Take expected = take;
  expected.frame_valid.assign(frames, 1);
  for (int m = 0; m < 3; ++m) {
    expected.valid[3 * 3 + m] = 0;
    expected.positions[3 * 3 + m].setConstant(q);
  }
  expect_same_takes(expected, back);
  EXPECT_FALSE(back.is_valid(1, 1));
  EXPECT_TRUE(back.is_valid(1, 2));
  EXPECT_EQ(back.units, Units::Millimetres);
  EXPECT_EQ(back.rate_hz, 120.0);
}

TEST(Trc, WritesTheOpticalLayout) {
  Take take;
  take.rate_hz = 60.0;
  take.units = Units::Centimetres;
  take.marker_names = {"Chin", "Nose"};
  take.timestamps_s = {0.0, 0.5};
  take.timecodes.resize(2);
  take.frame_valid = {1, 1};
  take.positions = {{1, 2, 3}, {4, 5, 6}, {1.25, 2, 3}, {7, 8, 9}};
  take.valid = {1, 1, 1, 0};
  const fs::path path = scratch_dir() / "layout.trc";
  write_trc(path, take);
  std::ifstream in(path);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text,
            "PathFileType\t4\t(X/Y/Z)\tlayout.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames\n"
            "60\t60\t2\t2\tcm\t60\t1\t2\n"
            "Frame#\tTime\tChin\t\t\tNose\t\t\n"
            "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
            "\n"
            "1\t0\t1\t2\t3\t4\t5\t6\n"
            "2\t0.5\t1.25\t2\t3\t\t\t\n");
}

TEST(Trc, EmptyFieldsAreMissingMarkers) {
  const Take take = read_trc(write_text("missing.trc", small_trc("mm", 3, kGoodRows)));
  ASSERT_EQ(take.frame_count(), 3u);
  ASSERT_EQ(take.marker_count(), 2u);
  EXPECT_EQ(take.marker_names, (std::vector<std::string>{"A", "B"}));
  EXPECT_EQ(take.rate_hz, 100.0);
  EXPECT_EQ(take.units, Units::Millimetres);
  EXPECT_TRUE(take.is_valid(0, 1));
  EXPECT_FALSE(take.is_valid(1, 1));
  EXPECT_TRUE(take.position(1, 1).array().isNaN().all());
  EXPECT_TRUE(take.is_valid(1, 0));
  EXPECT_EQ(take.position(2, 1), Eigen::Vector3d(4.2, 5.2, 6.2));
  EXPECT_EQ(take.timestamps_s, (std::vector<double>{0.0, 0.01, 0.02}));
}

TEST(Trc, AcceptsCrlfTrailingTabsAndTrailingBlankLines) {
  std::vector<std::string> rows = kGoodRows;
  rows[0] += "\t\t";
  rows.push_back("");
  const Take crlf = read_trc(write_text("crlf.trc", small_trc("m", 3, rows, "\r\n")));
  const Take lf = read_trc(write_text("lf.trc", small_trc("m", 3, kGoodRows)));
  expect_same_takes(lf, crlf);
  EXPECT_EQ(crlf.units, Units::Metres);
}

TEST(Trc, TimesCountFromTheFirstRow) {
  const Take take = read_trc(
      write_text("offset.trc",
                 small_trc("cm", 2, {"10\t2.5\t1\t2\t3\t4\t5\t6", "11\t2.75\t1\t2\t3\t4\t5\t6"})));
  EXPECT_EQ(take.timestamps_s, (std::vector<double>{0.0, 0.25}));
  EXPECT_EQ(take.units, Units::Centimetres);
}

TEST(Trc, RejectsAnUnknownUnit) {
  const std::string e = read_error(write_text("inch.trc", small_trc("inch", 3, kGoodRows)));
  EXPECT_TRUE(contains(e, "'inch'")) << e;
  EXPECT_TRUE(contains(e, "inch.trc' line 3")) << e;
}

TEST(Trc, RejectsAShortRow) {
  std::vector<std::string> rows = kGoodRows;
  rows[1] = "2\t0.01\t1.6\t2.6\t3.6\t4";  // 6 of 8 fields
  const std::string e = read_error(write_text("short.trc", small_trc("mm", 3, rows)));
  EXPECT_TRUE(contains(e, "read_trc")) << e;
  EXPECT_TRUE(contains(e, "short.trc' line 8")) << e;
  EXPECT_TRUE(contains(e, "6 fields, expected 8")) << e;
}

TEST(Trc, RejectsABlankLineInsideTheData) {
  std::vector<std::string> rows = kGoodRows;
  rows.insert(rows.begin() + 1, "");
  const std::string e = read_error(write_text("gap.trc", small_trc("mm", 4, rows)));
  EXPECT_TRUE(contains(e, "gap.trc' line 8")) << e;
}

TEST(Trc, RejectsANonNumericField) {
  std::vector<std::string> rows = kGoodRows;
  rows[2] = "3\t0.02\t1.7\t2.7\t3.7\t4.2\tabc\t6.2";
  const std::string e = read_error(write_text("text.trc", small_trc("mm", 3, rows)));
  EXPECT_TRUE(contains(e, "text.trc' line 9")) << e;
  EXPECT_TRUE(contains(e, "Y2")) << e;
  EXPECT_TRUE(contains(e, "'B'")) << e;
  EXPECT_TRUE(contains(e, "'abc'")) << e;

  rows = kGoodRows;
  rows[0] = "1\tzero\t1.5\t2.5\t3.5\t4\t5\t6";
  const std::string t = read_error(write_text("time.trc", small_trc("mm", 3, rows)));
  EXPECT_TRUE(contains(t, "time.trc' line 7")) << t;
  EXPECT_TRUE(contains(t, "'zero'")) << t;

  rows = kGoodRows;
  rows[1] = "2\t0.01\t1.6\tinf\t3.6\t4\t5\t6";
  const std::string inf = read_error(write_text("inf.trc", small_trc("mm", 3, rows)));
  EXPECT_TRUE(contains(inf, "inf.trc' line 8")) << inf;
  EXPECT_TRUE(contains(inf, "Y1")) << inf;
}

TEST(Trc, RejectsAPartlyEmptyMarker) {
  std::vector<std::string> rows = kGoodRows;
  rows[0] = "1\t0.00\t1.5\t\t3.5\t4\t5\t6";
  const std::string e = read_error(write_text("partial.trc", small_trc("mm", 3, rows)));
  EXPECT_TRUE(contains(e, "partial.trc' line 7")) << e;
  EXPECT_TRUE(contains(e, "'A'")) << e;
}

TEST(Trc, RejectsARowCountThatDisagreesWithNumFrames) {
  const std::string more = read_error(write_text("more.trc", small_trc("mm", 4, kGoodRows)));
  EXPECT_TRUE(contains(more, "line 3: NumFrames is 4 but the file has 3 data rows")) << more;
  EXPECT_TRUE(contains(more, "more.trc'")) << more;
  const std::string fewer = read_error(write_text("fewer.trc", small_trc("mm", 2, kGoodRows)));
  EXPECT_TRUE(contains(fewer, "NumFrames is 2 but the file has 3 data rows")) << fewer;
}

TEST(Trc, RejectsANameCountThatDisagreesWithNumMarkers) {
  std::string text = small_trc("mm", 3, kGoodRows);
  text.replace(text.find("\tB\t\t"), 4, "\t\t");
  const std::string e = read_error(write_text("names.trc", text));
  EXPECT_TRUE(contains(e, "names.trc' line 4")) << e;
  EXPECT_TRUE(contains(e, "holds 1 marker names but NumMarkers is 2")) << e;
}

TEST(Trc, RejectsOtherFilesAndMissingFiles) {
  const std::string e = read_error(write_text("other.trc", "hello\tworld\n"));
  EXPECT_TRUE(contains(e, "PathFileType")) << e;
  EXPECT_THROW(read_trc(scratch_dir() / "does_not_exist.trc"), IoError);
}

TEST(Trc, WriteRejectsATakeWithoutMarkers) {
  Take take;
  take.rate_hz = 30.0;
  EXPECT_THROW(write_trc(scratch_dir() / "empty.trc", take), InvalidInputError);
  take.rate_hz = 0.0;
  take.marker_names = {"a"};
  EXPECT_THROW(write_trc(scratch_dir() / "bad_rate.trc", take), InvalidInputError);
}

}  // namespace
}  // namespace facerelay
