#include "core/live_link_csv.h"

#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "core/errors.h"
#include "test_data.h"

namespace facerelay {
namespace {

namespace fs = std::filesystem;

fs::path scratch_dir() { return test::scratch_dir("facerelay_live_link_csv_test"); }

fs::path write_text(const std::string& name, const std::string& content) {
  const fs::path path = scratch_dir() / name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}

// The InvalidInputError message of reading `path`, or "" when it does not throw one.
std::string read_error(const fs::path& path) {
  try {
    read_live_link_csv(path);
  } catch (const InvalidInputError& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// A three-channel take: header, then rows "<timecode>,3,<a>,<b>,<c>" or given verbatim.
std::string small_csv(const std::vector<std::string>& rows,
                      const std::string& count_name = "BlendShapeCount",
                      const std::string& eol = "\n") {
  std::string s = "Timecode," + count_name + ",JawOpen,EyeBlinkLeft,HeadYaw" + eol;
  for (const auto& r : rows) s += r + eol;
  return s;
}

const std::vector<std::string> kGoodRows = {
    "01:02:03:04.500,3,0.1,0.2,-0.3",
    "01:02:03:06.500,3,0.4,0.5,-0.6",
    "01:02:03:08.500,0",
    "01:02:03:10.500,3,0.7,0.8,0.9",
};

// The seven takes, read once. Frame counts are `wc -l` minus the header line; lost rows
// are `grep -c '^[^,]*,0$'`; durations are last minus first timecode of the file.
struct CsvTake {
  const char* file;
  std::size_t frames;
  std::size_t lost;
  double rate;
  double duration_s;
};
const CsvTake kTakes[] = {
    // 00:32:09:07.867 … 00:32:14:35.066
    {"takes/arkit/MySlate_3_iPhone_60hz.csv", 328, 0, 60.0, 5.0 + (35.066 - 7.867) / 60.0},
    // 12:27:47:47.169 … 12:28:55:24.614
    {"takes/arkit/S07-001.csv", 2028, 0, 30.0, 68.0 + (24.614 - 47.169) / 60.0},
    // 16:48:39:43.245 … 16:49:44:24.684
    {"takes/arkit/S88-001.csv", 1939, 277, 30.0, 65.0 + (24.684 - 43.245) / 60.0},
    // 13:13:04:31.652 … 13:15:18:54.561
    {"takes/arkit/alex_rom_3.csv", 4030, 0, 30.0, 134.0 + (54.561 - 31.652) / 60.0},
    // 16:55:51:38.453 … 16:57:58:37.410
    {"takes/arkit/alex_rom_4.csv", 3809, 0, 30.0, 127.0 + (37.410 - 38.453) / 60.0},
    // 12:21:59:06.595 … 12:23:03:20.065
    {"takes/arkit/apfel.csv", 1926, 35, 30.0, 64.0 + (20.065 - 6.595) / 60.0},
    // 12:24:24:19.960 … 12:25:28:05.435
    {"takes/arkit/facial.csv", 1913, 0, 30.0, 64.0 + (5.435 - 19.960) / 60.0},
};

const Take& csv_take(const std::string& file) {
  static std::map<std::string, Take> takes;
  auto it = takes.find(file);
  if (it == takes.end()) it = takes.emplace(file, read_live_link_csv(test::data_path(file))).first;
  return it->second;
}

void expect_same_takes(const Take& a, const Take& b) {
  EXPECT_EQ(a.rate_hz, b.rate_hz);
  EXPECT_EQ(a.channel_names, b.channel_names);
  EXPECT_EQ(a.timestamps_s, b.timestamps_s);
  EXPECT_EQ(a.timecodes, b.timecodes);
  EXPECT_EQ(a.frame_valid, b.frame_valid);
  ASSERT_EQ(a.channels.size(), b.channels.size());
  std::size_t mismatches = 0;
  for (std::size_t i = 0; i < a.channels.size(); ++i) {
    const bool both_nan = std::isnan(a.channels[i]) && std::isnan(b.channels[i]);
    if (!both_nan && a.channels[i] != b.channels[i]) ++mismatches;
  }
  EXPECT_EQ(mismatches, 0u);
}

TEST(LiveLinkCsv, ReadsEveryArkitTake) {
  for (const auto& t : kTakes) {
    SCOPED_TRACE(t.file);
    const Take& take = csv_take(t.file);
    EXPECT_NO_THROW(take.check());
    EXPECT_EQ(take.frame_count(), t.frames);
    EXPECT_EQ(take.channel_count(), 61u);
    EXPECT_EQ(take.channel_names.front(), "EyeBlinkLeft");
    EXPECT_EQ(take.channel_names.back(), "RightEyeRoll");
    EXPECT_EQ(take.rate_hz, t.rate);
    EXPECT_EQ(take.marker_count(), 0u);
    EXPECT_EQ(take.timestamps_s.front(), 0.0);
    EXPECT_NEAR(take.timestamps_s.back(), t.duration_s, 1e-9);
    std::size_t lost = 0;
    std::size_t nan_in_lost = 0;
    std::size_t nan_in_valid = 0;
    for (std::size_t f = 0; f < take.frame_count(); ++f) {
      ASSERT_TRUE(take.timecodes[f].has_value());
      if (f > 0) {
        EXPECT_GT(take.timestamps_s[f], take.timestamps_s[f - 1]);
      }
      lost += take.frame_valid[f] == 0;
      for (std::size_t c = 0; c < take.channel_count(); ++c) {
        (take.frame_valid[f] ? nan_in_valid : nan_in_lost) += std::isnan(take.channel(f, c));
      }
    }
    EXPECT_EQ(lost, t.lost);
    EXPECT_EQ(nan_in_lost, t.lost * 61);
    EXPECT_EQ(nan_in_valid, 0u);
  }
}

TEST(LiveLinkCsv, FirstRowOfAlexRom3MatchesTheFile) {
  // "13:13:04:31.652,61,0.1236470118,0.2802172601,0.0557254404,…,0.0058006854"
  const Take& take = csv_take("takes/arkit/alex_rom_3.csv");
  const Timecode tc = *take.timecodes[0];
  EXPECT_EQ(tc.hours, 13);
  EXPECT_EQ(tc.minutes, 13);
  EXPECT_EQ(tc.seconds, 4);
  EXPECT_EQ(tc.frames, 31);
  EXPECT_EQ(tc.subframe, 0.652);
  EXPECT_EQ(tc.base_rate, 60);
  EXPECT_EQ(take.channel(0, 0), 0.1236470118);
  EXPECT_EQ(take.channel(0, 1), 0.2802172601);
  EXPECT_EQ(take.channel(0, 2), 0.0557254404);
  EXPECT_EQ(take.channel(0, 60), 0.0058006854);
  // The next row is 13:13:04:33.651: 1.999 frames of the 60 fps base later.
  EXPECT_NEAR(take.timestamps_s[1], 1.999 / 60.0, 1e-15);
}

TEST(LiveLinkCsv, LostTrackingRowsOfS88AreInvalidFrames) {
  // grep -n '^[^,]*,0$' S88-001.csv: 277 rows, the first on line 384
  // (16:48:52:29.134,0), the last on line 1865; frame = line - 2.
  const Take& take = csv_take("takes/arkit/S88-001.csv");
  EXPECT_EQ(take.frame_valid[381], 1);
  EXPECT_EQ(take.frame_valid[382], 0);
  EXPECT_EQ(take.frame_valid[1863], 0);
  EXPECT_EQ(take.frame_valid[1864], 1);
  EXPECT_TRUE(std::isnan(take.channel(382, 0)));
  EXPECT_EQ(take.timecodes[382]->frames, 29);
  EXPECT_EQ(take.timecodes[382]->subframe, 0.134);
  // A lost frame still has its time: the rows around it keep the 30 Hz spacing.
  EXPECT_NEAR(take.timestamps_s[383] - take.timestamps_s[382], 2.0 / 60.0, 1e-4);
}

TEST(LiveLinkCsv, RoundTripIsExact) {
  for (const char* file : {"takes/arkit/S88-001.csv", "takes/arkit/MySlate_3_iPhone_60hz.csv"}) {
    SCOPED_TRACE(file);
    const Take& take = csv_take(file);
    const fs::path path = scratch_dir() / fs::path(file).filename();
    write_live_link_csv(path, take);
    expect_same_takes(take, read_live_link_csv(path));
  }
}

TEST(LiveLinkCsv, WritesTheLiveLinkLayout) {
  Take take;
  take.rate_hz = 30.0;
  take.channel_names = {"JawOpen", "HeadYaw"};
  take.timestamps_s = {0.0, 1.0 / 30.0, 2.0 / 30.0};
  take.timecodes = {Timecode{23, 59, 59, 58, 0.9996, 60}, std::nullopt, std::nullopt};
  take.frame_valid = {1, 0, 1};
  take.channels = {0.25, -0.125, std::nan(""), std::nan(""), 1.0, 0.1};
  const fs::path path = scratch_dir() / "layout.csv";
  write_live_link_csv(path, take);
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // A fraction that rounds to a whole frame carries; frames without a timecode count
  // their timestamps from midnight.
  EXPECT_EQ(text,
            "Timecode,BlendShapeCount,JawOpen,HeadYaw\n"
            "23:59:59:59.000,2,0.25,-0.125\n"
            "00:00:00:02.000,0\n"
            "00:00:00:04.000,2,1,0.1\n");
}

TEST(LiveLinkCsv, ReadsSmallTakesAndTheBlendshapeCountSpelling) {
  const Take take =
      read_live_link_csv(write_text("lower_s.csv", small_csv(kGoodRows, "BlendshapeCount")));
  ASSERT_EQ(take.frame_count(), 4u);
  EXPECT_EQ(take.channel_names, (std::vector<std::string>{"JawOpen", "EyeBlinkLeft", "HeadYaw"}));
  EXPECT_EQ(take.rate_hz, 30.0);
  EXPECT_EQ(take.frame_valid, (std::vector<std::uint8_t>{1, 1, 0, 1}));
  EXPECT_EQ(take.channel(1, 2), -0.6);
  EXPECT_EQ(take.channel(3, 2), 0.9);
  EXPECT_TRUE(std::isnan(take.channel(2, 1)));
  EXPECT_NEAR(take.timestamps_s[3], 6.0 / 60.0, 1e-12);

  const Take crlf = read_live_link_csv(write_text(
      "crlf.csv", "\xEF\xBB\xBF" + small_csv(kGoodRows, "BlendShapeCount", "\r\n") + "\r\n"));
  expect_same_takes(take, crlf);
}

TEST(LiveLinkCsv, TimestampsPassMidnight) {
  const Take take = read_live_link_csv(
      write_text("midnight.csv", small_csv({"23:59:59:58.000,3,0,0,0", "00:00:00:00.000,3,0,0,0",
                                            "00:00:00:02.000,3,0,0,0"})));
  EXPECT_NEAR(take.timestamps_s[1], 2.0 / 60.0, 1e-9);
  EXPECT_NEAR(take.timestamps_s[2], 4.0 / 60.0, 1e-9);
  EXPECT_EQ(take.rate_hz, 30.0);
}

TEST(LiveLinkCsv, RateIsTheMedianStepSnappedToCommonRates) {
  // Steps of 2.4 frames of 60 fps: 25 Hz; one long gap does not move the median.
  const Take pal = read_live_link_csv(
      write_text("pal.csv", small_csv({"00:00:00:00.000,3,0,0,0", "00:00:00:02.400,3,0,0,0",
                                       "00:00:00:04.800,3,0,0,0", "00:00:00:30.000,3,0,0,0"})));
  EXPECT_EQ(pal.rate_hz, 25.0);
  // 29.97 Hz timecodes (steps of 2.002 frames) snap to 30.
  const Take ntsc = read_live_link_csv(
      write_text("ntsc.csv", small_csv({"00:00:00:00.000,3,0,0,0", "00:00:00:02.002,3,0,0,0",
                                        "00:00:00:04.004,3,0,0,0"})));
  EXPECT_EQ(ntsc.rate_hz, 30.0);
  // Steps of 3 frames: 20 Hz is no common rate and stays as measured.
  const Take odd = read_live_link_csv(
      write_text("odd.csv", small_csv({"00:00:00:00.000,3,0,0,0", "00:00:00:03.000,3,0,0,0",
                                       "00:00:00:06.000,3,0,0,0"})));
  EXPECT_NEAR(odd.rate_hz, 20.0, 1e-9);
}

TEST(LiveLinkCsv, RejectsABadTimecode) {
  for (const std::string tc : {"01:02:03", "01:02:03:xx.500", "01:61:03:04.500", "01:02:03:60.000",
                               "01-02-03-04.500", "01:02:03:04.", ""}) {
    SCOPED_TRACE(tc);
    std::vector<std::string> rows = kGoodRows;
    rows[1] = tc + ",3,0.4,0.5,-0.6";
    const std::string e = read_error(write_text("timecode.csv", small_csv(rows)));
    EXPECT_TRUE(contains(e, "read_live_link_csv")) << e;
    EXPECT_TRUE(contains(e, "timecode.csv' line 3")) << e;
    EXPECT_TRUE(contains(e, "bad timecode '" + tc + "'")) << e;
  }
}

TEST(LiveLinkCsv, RejectsANonNumericField) {
  std::vector<std::string> rows = kGoodRows;
  rows[3] = "01:02:03:10.500,3,0.7,abc,0.9";
  const std::string e = read_error(write_text("text.csv", small_csv(rows)));
  EXPECT_TRUE(contains(e, "text.csv' line 5")) << e;
  EXPECT_TRUE(contains(e, "EyeBlinkLeft")) << e;
  EXPECT_TRUE(contains(e, "'abc'")) << e;
}

TEST(LiveLinkCsv, RejectsAWrongFieldCount) {
  std::vector<std::string> rows = kGoodRows;
  rows[0] = "01:02:03:04.500,3,0.1,0.2";
  const std::string e = read_error(write_text("short.csv", small_csv(rows)));
  EXPECT_TRUE(contains(e, "short.csv' line 2")) << e;
  EXPECT_TRUE(contains(e, "4 fields, expected 5")) << e;
  // Two fields are a lost-tracking row only when the count is 0.
  rows = kGoodRows;
  rows[2] = "01:02:03:08.500,3";
  const std::string two = read_error(write_text("two.csv", small_csv(rows)));
  EXPECT_TRUE(contains(two, "two.csv' line 4")) << two;
}

TEST(LiveLinkCsv, RejectsACountThatIsNotTheNumberOfNames) {
  std::vector<std::string> rows = kGoodRows;
  rows[1] = "01:02:03:06.500,61,0.4,0.5,-0.6";
  const std::string e = read_error(write_text("count.csv", small_csv(rows)));
  EXPECT_TRUE(contains(e, "count.csv' line 3")) << e;
  EXPECT_TRUE(contains(e, "'61'")) << e;
}

TEST(LiveLinkCsv, RejectsBadHeadersAndBackwardTime) {
  const std::string header = read_error(write_text("header.csv", "Time,Count,JawOpen\n"));
  EXPECT_TRUE(contains(header, "header.csv' line 1")) << header;
  const std::string twice =
      read_error(write_text("twice.csv", "Timecode,BlendShapeCount,JawOpen,JawOpen\n"));
  EXPECT_TRUE(contains(twice, "'JawOpen' appears twice")) << twice;
  std::vector<std::string> rows = kGoodRows;
  rows[2] = "01:02:03:02.000,0";
  const std::string back = read_error(write_text("back.csv", small_csv(rows)));
  EXPECT_TRUE(contains(back, "back.csv' line 4")) << back;
  EXPECT_TRUE(contains(back, "earlier")) << back;
  const std::string one = read_error(write_text("one.csv", small_csv({kGoodRows[0]})));
  EXPECT_TRUE(contains(one, "at least two")) << one;
  EXPECT_THROW(read_live_link_csv(scratch_dir() / "does_not_exist.csv"), IoError);
}

TEST(LiveLinkCsv, WriteRejectsNonFiniteValuesAndEmptyTakes) {
  Take take;
  take.rate_hz = 30.0;
  EXPECT_THROW(write_live_link_csv(scratch_dir() / "none.csv", take), InvalidInputError);
  take.channel_names = {"JawOpen"};
  take.timestamps_s = {0.0};
  take.timecodes = {std::nullopt};
  take.frame_valid = {1};
  take.channels = {std::nan("")};
  EXPECT_THROW(write_live_link_csv(scratch_dir() / "nan.csv", take), InvalidInputError);
}

// ---- ARKit → ICT ----

std::set<std::string> kit_expressions() {
  std::set<std::string> names;
  for (const auto& entry : fs::directory_iterator(test::data_path("ict-facekit/expressions"))) {
    if (entry.path().extension() == ".obj") names.insert(entry.path().stem().string());
  }
  return names;
}

TEST(ArkitToIct, EveryKitExpressionIsDrivenByExactlyOneEntry) {
  const std::set<std::string> kit = kit_expressions();
  ASSERT_EQ(kit.size(), 53u);
  std::map<std::string, int> drives;
  for (const auto& d : arkit_to_ict()) {
    EXPECT_TRUE(kit.count(d.expression)) << d.arkit << " -> " << d.expression << " is no kit file";
    ++drives[d.expression];
  }
  EXPECT_EQ(arkit_to_ict().size(), 53u);
  for (const auto& e : kit) EXPECT_EQ(drives[e], 1) << e;
}

TEST(ArkitToIct, EveryArkitShapeOfARealHeaderIsMapped) {
  const Take& take = csv_take("takes/arkit/alex_rom_3.csv");
  std::map<std::string, int> mapped;
  for (const auto& d : arkit_to_ict()) {
    EXPECT_GE(take.channel_index(d.arkit), 0) << d.arkit << " is not a Live Link channel";
    ++mapped[d.arkit];
  }
  const std::set<std::string> unmapped = {
      "TongueOut",    "HeadYaw",     "HeadPitch",   "HeadRoll",      "LeftEyeYaw",
      "LeftEyePitch", "LeftEyeRoll", "RightEyeYaw", "RightEyePitch", "RightEyeRoll"};
  for (const auto& name : take.channel_names) {
    const int expected = unmapped.count(name)                             ? 0
                         : (name == "BrowInnerUp" || name == "CheekPuff") ? 2
                                                                          : 1;
    EXPECT_EQ(mapped[name], expected) << name;
  }
  EXPECT_EQ(take.channel_count() - unmapped.size(), 51u);
}

TEST(ArkitToIct, FollowsTheNamingRule) {
  std::map<std::string, std::vector<std::string>> by_arkit;
  for (const auto& d : arkit_to_ict()) by_arkit[d.arkit].push_back(d.expression);
  EXPECT_EQ(by_arkit["EyeBlinkLeft"], (std::vector<std::string>{"eyeBlink_L"}));
  EXPECT_EQ(by_arkit["EyeBlinkRight"], (std::vector<std::string>{"eyeBlink_R"}));
  EXPECT_EQ(by_arkit["MouthUpperUpRight"], (std::vector<std::string>{"mouthUpperUp_R"}));
  EXPECT_EQ(by_arkit["BrowInnerUp"], (std::vector<std::string>{"browInnerUp_L", "browInnerUp_R"}));
  EXPECT_EQ(by_arkit["CheekPuff"], (std::vector<std::string>{"cheekPuff_L", "cheekPuff_R"}));
  EXPECT_EQ(by_arkit["JawLeft"], (std::vector<std::string>{"jawLeft"}));
  EXPECT_EQ(by_arkit["JawRight"], (std::vector<std::string>{"jawRight"}));
  EXPECT_EQ(by_arkit["MouthLeft"], (std::vector<std::string>{"mouthLeft"}));
  EXPECT_EQ(by_arkit["MouthRight"], (std::vector<std::string>{"mouthRight"}));
  EXPECT_EQ(by_arkit.count("TongueOut"), 0u);
  // Every other entry: Left/Right suffix → _L/_R, first letter lower-cased.
  for (const auto& d : arkit_to_ict()) {
    if (d.arkit == "BrowInnerUp" || d.arkit == "CheekPuff" || d.arkit == "JawLeft" ||
        d.arkit == "JawRight" || d.arkit == "MouthLeft" || d.arkit == "MouthRight") {
      continue;
    }
    std::string rule = d.arkit;
    rule[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(rule[0])));
    if (rule.ends_with("Left")) rule = rule.substr(0, rule.size() - 4) + "_L";
    if (rule.ends_with("Right")) rule = rule.substr(0, rule.size() - 5) + "_R";
    EXPECT_EQ(d.expression, rule) << d.arkit;
  }
}

}  // namespace
}  // namespace facerelay
