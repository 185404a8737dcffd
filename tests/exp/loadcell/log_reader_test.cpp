// Reading load-cell logs: every accepted format variant gives the same SI columns, and every
// malformed input is an InputError whose message names the file, the line, the column, the value
// and the rule.
#include "exp/loadcell/log_reader.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "core/error.hpp"
#include "exp/loadcell/synthetic.hpp"
#include "test_util.hpp"

namespace hopper::loadcell {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

// Message of the InputError thrown by parsing `text` (empty if none).
std::string ErrorOf(const std::string& text, const ReadOptions& options = {}) {
  ReadOptions o = options;
  o.min_samples = std::min<std::int64_t>(o.min_samples, 3);
  try {
    ParseLoadcellLog(text, "log.csv", o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

LoadcellLog Parse(const std::string& text, ReadOptions o = {}) {
  o.min_samples = 3;
  return ParseLoadcellLog(text, "log.csv", o);
}

TEST(LogReader, SplitsNamesAndUnits) {
  std::string b, u;
  SplitNameAndUnit("t [ms]", &b, &u);
  EXPECT_EQ(b, "t");
  EXPECT_EQ(u, "ms");
  SplitNameAndUnit("mass_g", &b, &u);
  EXPECT_EQ(b, "mass");
  EXPECT_EQ(u, "g");
  SplitNameAndUnit("force (N)", &b, &u);
  EXPECT_EQ(u, "N");
  SplitNameAndUnit("weight/kg", &b, &u);
  EXPECT_EQ(u, "kg");
  SplitNameAndUnit("flow_rate", &b, &u);
  EXPECT_EQ(b, "flow_rate");
  EXPECT_EQ(u, "");
}

TEST(LogReader, EveryFormatVariantGivesTheSameColumns) {
  SyntheticLoadcellOptions o;
  o.seed = test::Seed();
  const LoadcellLog truth = GenerateSyntheticLog(o, nullptr);
  struct Variant {
    const char* name;
    LogFormat format;
  };
  std::vector<Variant> variants;
  LogFormat f;
  variants.push_back({"comma, s, g", f});
  f = LogFormat{};
  f.delimiter = ';';
  f.decimal = ',';
  f.time_unit = "ms";
  f.mass_unit = "kg";
  f.bracket_units = true;
  f.crlf = true;
  variants.push_back({"semicolon, decimal comma, ms, kg, CRLF", f});
  f = LogFormat{};
  f.delimiter = '\t';
  f.mass_unit = "N";
  variants.push_back({"tab, force in N", f});
  f = LogFormat{};
  f.bom = true;
  f.trailing_blank_lines = 3;
  variants.push_back({"BOM, trailing blank lines", f});
  f = LogFormat{};
  f.delimiter = ' ';
  f.time_unit = "ms";
  variants.push_back({"blanks, ms", f});
  for (const Variant& v : variants) {
    SCOPED_TRACE(v.name);
    const std::string text = FormatLoadcellCsv(truth, v.format, {"a comment", "another one"});
    const LoadcellLog log = ParseLoadcellLog(text, "variant.csv", ReadOptions{});
    ASSERT_EQ(log.size(), truth.size());
    const double mass_tol = v.format.mass_unit == "N" ? 1e-5 / 9.80665 : 1e-9;  // 5 decimals in N
    for (std::size_t i = 0; i < log.size(); i += 97) {
      EXPECT_NEAR(log.time_s[i], truth.time_s[i], 1e-9);
      EXPECT_NEAR(log.mass_kg[i], truth.mass_kg[i], mass_tol);
    }
    EXPECT_EQ(log.n_gaps, 1);  // the generator drops one run of samples
  }
}

TEST(LogReader, ColumnsByNameOrNumberAndUnitsByFlag) {
  const std::string text = "# rig 2\nindex,t,load\n1,0.00,100\n2,0.02,101\n3,0.04,102\n4,0.06,103\n";
  EXPECT_THAT(ErrorOf(text), AllOf(HasSubstr("log.csv:2"), HasSubstr("\"t\" declares no unit"), HasSubstr("--time-unit")));
  ReadOptions o;
  o.time_unit = "s";
  o.mass_unit = "g";
  LoadcellLog log = Parse(text, o);
  EXPECT_EQ(log.time_column, "t");
  EXPECT_EQ(log.mass_column, "load");
  EXPECT_DOUBLE_EQ(log.mass_kg[3], 0.103);
  o.time_column = "2";
  o.mass_column = "3";
  log = Parse(text, o);
  EXPECT_DOUBLE_EQ(log.time_s[2], 0.04);
}

TEST(LogReader, NoHeaderNeedsNumbersAndUnits) {
  const std::string text = "0.00\t5\t100\n0.02\t5\t101\n0.04\t5\t103\n";
  ReadOptions o;
  o.has_header = false;
  EXPECT_THAT(ErrorOf(text, o), HasSubstr("declares no unit"));
  o.time_unit = "s";
  o.mass_unit = "g";
  o.mass_column = "3";
  const LoadcellLog log = Parse(text, o);
  EXPECT_EQ(log.mass_column, "column 3");
  EXPECT_DOUBLE_EQ(log.mass_kg[2], 0.103);
  o.mass_column = "mass";
  EXPECT_THAT(ErrorOf(text, o), HasSubstr("needs a column number"));
}

// Each malformed input: the message names file:line, the column, the value and the rule.
TEST(LogReader, MalformedInputsNameLineColumnValueAndRule) {
  const std::string head = "time_s,mass_g\n0.00,100\n0.02,101\n";
  EXPECT_THAT(ErrorOf(head + "0.04,abc\n"),
              AllOf(HasSubstr("log.csv:4:"), HasSubstr("column \"mass_g\""), HasSubstr("\"abc\" is not a number"),
                    HasSubstr("decimal point is '.'")));
  EXPECT_THAT(ErrorOf(head + "0.04,\n"), AllOf(HasSubstr("log.csv:4:"), HasSubstr("mass_g"), HasSubstr("empty value")));
  EXPECT_THAT(ErrorOf(head + "0.04,NaN\n"), AllOf(HasSubstr("log.csv:4:"), HasSubstr("\"NaN\" is not a finite number")));
  EXPECT_THAT(ErrorOf(head + "0.02,102\n"),
              AllOf(HasSubstr("log.csv:4:"), HasSubstr("column \"time_s\""), HasSubstr("repeats line 3"),
                    HasSubstr("increase strictly")));
  EXPECT_THAT(ErrorOf(head + "0.01,102\n"), AllOf(HasSubstr("log.csv:4:"), HasSubstr("earlier than line 3")));
  EXPECT_THAT(ErrorOf(head + "0.04\n"), AllOf(HasSubstr("log.csv:4:"), HasSubstr("1 field(s)"), HasSubstr("\"mass_g\" is number 2")));
  EXPECT_THAT(ErrorOf("time_s,mass [lb]\n0,1\n0.02,2\n0.04,3\n"),
              AllOf(HasSubstr("log.csv:1:"), HasSubstr("\"mass [lb]\""), HasSubstr("\"lb\" is not one of g, kg, mg, N")));
  EXPECT_THAT(ErrorOf("clock_s,mass_g\n0,1\n0.02,2\n0.04,3\n"),
              AllOf(HasSubstr("log.csv:1:"), HasSubstr("no time column"), HasSubstr("\"clock_s\"")));
  ReadOptions o;
  o.time_column = "zeit";
  EXPECT_THAT(ErrorOf(head + "0.04,102\n", o), AllOf(HasSubstr("--time-col"), HasSubstr("\"zeit\" is not a column")));
  // Semicolon file whose decimal separator was forced to '.' but is ','.
  o = ReadOptions{};
  o.decimal = '.';
  EXPECT_THAT(ErrorOf("time_s;mass_g\n0.00;12,5\n0.02;13,0\n0.04;13,5\n", o),
              AllOf(HasSubstr("log.csv:2:"), HasSubstr("\"12,5\" is not a number (decimal point is '.', delimiter ';')")));
  // Too few samples.
  ReadOptions few;
  few.min_samples = 100;
  try {
    ParseLoadcellLog(head, "short.csv", few);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("short.csv"), HasSubstr("2 samples, expected at least 100")));
  }
  EXPECT_THAT(ErrorOf("# only a comment\n\n"), HasSubstr("no header and no data"));
}

TEST(LogReader, GapsAreCountedAndWarned) {
  std::string text = "time_s,mass_g\n";
  for (int i = 0; i < 200; ++i) {
    if (i >= 50 && i < 60) continue;  // 10 dropped samples
    if (i >= 120 && i < 123) continue;  // 3 more
    text += std::to_string(i * 0.02) + "," + std::to_string(100 + i) + "\n";
  }
  test::LogCapture capture;
  const LoadcellLog log = Parse(text);
  EXPECT_EQ(log.n_gaps, 2);
  EXPECT_EQ(log.n_dropped_samples, 13);
  EXPECT_NEAR(log.longest_gap_s, 0.22, 1e-9);
  EXPECT_TRUE(capture.Contains("2 gap(s)"));
  EXPECT_TRUE(capture.Contains("13 dropped sample(s)"));
}

}  // namespace
TEST(FollowLogs, WaitsUntilTheFileStopsChangingAndTimesOut) {
  // A writer appends a line every 20 ms for 0.4 s: the follow returns only after the last one
  // (with the final size) and after the idle time; with a timeout shorter than the writing it
  // is an error naming the file; a missing file is an error at once.
  test::ScratchDir dir("loadcell_follow");
  const std::string path = dir / "log.csv";
  std::ofstream(path) << "time_s,mass_g\n";
  auto write_lines = [&] {
    for (int k = 0; k < 20; ++k) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      std::ofstream(path, std::ios::app) << k * 0.02 << "," << k << "\n";
    }
  };
  FollowOptions o;
  o.idle_s = 0.8;  // well above the writer's 20 ms steps, so a loaded machine does not end it early
  o.poll_s = 0.02;
  std::thread writer(write_lines);
  const FollowReport report = FollowLogsUntilIdle({path}, o);
  writer.join();
  ASSERT_EQ(report.bytes.size(), 1u);
  EXPECT_EQ(report.bytes[0], std::filesystem::file_size(path));
  EXPECT_GE(report.waited_s, o.idle_s);
  o.timeout_s = 0.1;
  o.idle_s = 2.0;
  std::thread again(write_lines);
  try {
    FollowLogsUntilIdle({path}, o);
    ADD_FAILURE() << "no timeout";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()), ::testing::AllOf(::testing::HasSubstr("log.csv"), ::testing::HasSubstr("still changing")));
  }
  again.join();
  EXPECT_THROW(FollowLogsUntilIdle({dir / "none.csv"}, FollowOptions{}), InputError);
  o.poll_s = 5.0;
  EXPECT_THROW(FollowLogsUntilIdle({path}, o), InputError);  // poll > idle
}

}  // namespace hopper::loadcell
