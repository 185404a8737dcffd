// hopper rate / hopper synth loadcell as a user runs them: every malformed log gives exit
// status 2, a message with file:line (or the reason) and no output for that file; in a campaign
// a bad file is skipped, the others are processed and the exit status says so; outputs are not
// overwritten without --force; the campaign table has the documented columns.
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "core/h5.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }
std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// A clean synthetic log as text (through the CLI generator).
std::string CleanLog(const test::ScratchDir& dir) {
  const test::CommandResult r =
      test::RunHopper("--quiet synth loadcell --out " + (dir / "clean.csv") + " --q-grains-s 477 --seed 3");
  EXPECT_EQ(r.status, 0) << r.err;
  return Slurp(dir / "clean.csv");
}

// Replaces the n-th data line (0-based, after the header) of a log.
std::string ReplaceDataLine(const std::string& text, int n, const std::string& replacement, int* line_number) {
  std::stringstream in(text);
  std::string line, out;
  int data = -1, number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line[0] != '#') ++data;
    if (data == n + 0 && data > 0 && line[0] != '#') {
      out += replacement + "\n";
      *line_number = number;
      data = 1 << 30;  // replace once
      continue;
    }
    out += line + "\n";
  }
  return out;
}

struct BadCase {
  const char* name;
  std::string replacement;  // data line 100 becomes this ("" = special cases below)
  const char* expected;
  bool with_line;
};

TEST(RateCli, EveryMalformedLogIsRejectedWithItsLineAndNothingIsWritten) {
  test::ScratchDir dir("loadcell_cli_bad");
  const std::string clean = CleanLog(dir);
  const std::vector<BadCase> cases = {
      {"non_numeric", "2.000,1x3", "\"1x3\" is not a number", true},
      {"empty", "2.000,", "empty value", true},
      {"nan", "2.000,nan", "\"nan\" is not a finite number", true},
      {"repeated", "1.960,300", "repeats line", true},
      {"backwards", "1.500,300", "is earlier than line", true},
      {"missing_field", "2.000", "1 field(s)", true},
  };
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.name);
    int line = 0;
    const std::string path = dir / (std::string(c.name) + ".csv");
    Write(path, ReplaceDataLine(clean, 100, c.replacement, &line));
    const test::CommandResult r = test::RunHopper("rate " + path + " --out " + (dir / "out"));
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_THAT(r.err, AllOf(HasSubstr(path + ":" + std::to_string(line) + ":"), HasSubstr(c.expected)));
    EXPECT_FALSE(std::filesystem::exists(dir / ("out/files/" + std::string(c.name) + ".json")));
  }
  // Too few samples; no unit; no steady part (a flat log: nothing flows).
  std::string few = "time_s,mass_g\n";
  for (int i = 0; i < 20; ++i) few += std::to_string(0.02 * i) + ",100\n";
  Write(dir / "few.csv", few);
  std::string no_unit = "time,mass\n";
  std::string flat = "time_s,mass_g\n";
  for (int i = 0; i < 1000; ++i) {
    no_unit += std::to_string(0.02 * i) + ",100\n";
    flat += std::to_string(0.02 * i) + "," + std::to_string(250 + (i % 7 == 0)) + "\n";
  }
  Write(dir / "nounit.csv", no_unit);
  Write(dir / "flat.csv", flat);
  const std::vector<std::pair<std::string, std::string>> more = {
      {"few", "20 samples, expected at least 100"},
      {"nounit", "nounit.csv:1: time column \"time\" declares no unit"},
      {"flat", "flat.csv: no usable steady part"}};
  for (const auto& [name, expected] : more) {
    SCOPED_TRACE(name);
    const test::CommandResult r = test::RunHopper("rate " + (dir / (name + ".csv")) + " --out " + (dir / "out"));
    EXPECT_EQ(r.status, 2) << r.err;
    EXPECT_THAT(r.err, HasSubstr(expected));
    EXPECT_FALSE(std::filesystem::exists(dir / ("out/files/" + name + ".json")));
  }
  // A gap is accepted with a warning that counts the dropped samples.
  const test::CommandResult ok = test::RunHopper("rate " + (dir / "clean.csv") + " --out " + (dir / "out"));
  EXPECT_EQ(ok.status, 0) << ok.err;
  EXPECT_THAT(ok.err, AllOf(HasSubstr("1 gap(s)"), HasSubstr("dropped sample(s)")));
  EXPECT_THAT(ok.out, HasSubstr("Q = "));
  EXPECT_TRUE(std::filesystem::exists(dir / "out/files/clean.json"));
  // Not overwritten without --force.
  const test::CommandResult again = test::RunHopper("rate " + (dir / "clean.csv") + " --out " + (dir / "out"));
  EXPECT_EQ(again.status, 2);
  EXPECT_THAT(again.err, HasSubstr("exists"));
  EXPECT_EQ(test::RunHopper("rate " + (dir / "clean.csv") + " --out " + (dir / "out") + " --force").status, 0);
  // Bad options.
  EXPECT_THAT(test::RunHopper("rate " + (dir / "clean.csv") + " --window 5:2").err, HasSubstr("START < END"));
  EXPECT_EQ(test::RunHopper("rate " + (dir / "clean.csv") + " --delimiter pipe").status, 2);
}

TEST(RateCli, CampaignSkipsABadFileAndWritesTheRest) {
  test::ScratchDir dir("loadcell_cli_campaign");
  const test::CommandResult gen = test::RunHopper(
      "--quiet synth loadcell --campaign " + dir.path().string() +
      " --outlet-mm 18 --wb-over-d 1,10 --repeats 4 --q0-grains-s 477 --beta1 0.29 --beta2 1.3 --seed 5");
  ASSERT_EQ(gen.status, 0) << gen.err;
  // Break repeat 3 of W_B = 2 mm.
  const std::string bad = dir / "D18_WB02.00mm_r3.csv";
  ASSERT_TRUE(std::filesystem::exists(bad));
  int line = 0;
  Write(bad, ReplaceDataLine(Slurp(bad), 50, "x\t1", &line));
  const std::string out = dir / "out";
  const test::CommandResult r = test::RunHopper("--quiet rate --manifest " + (dir / "manifest.toml") + " --out " + out);
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_THAT(r.err, AllOf(HasSubstr(bad + ":" + std::to_string(line) + ":"), HasSubstr("skipped"),
                           HasSubstr("1 of 8 file(s) skipped")));
  EXPECT_FALSE(std::filesystem::exists(out + "/files/D18_WB02.00mm_r3.json"));
  EXPECT_TRUE(std::filesystem::exists(out + "/files/D18_WB02.00mm_r2.json"));
  EXPECT_TRUE(std::filesystem::exists(out + "/files/D18_WB20.00mm_r4.json"));
  const std::string csv = Slurp(out + "/campaign.csv");
  EXPECT_THAT(csv, HasSubstr("D_mm,W_B_mm,W_mm,d_mm,n_repeats,n_used,Q_grains_per_s,Q_se_grains_per_s,Q_sd_grains_per_s,"
                             "Q_ci95_low_grains_per_s,Q_ci95_high_grains_per_s,Q_g_per_s,Q_se_g_per_s,flags\n"));
  EXPECT_THAT(csv, HasSubstr("18,2,22,2,4,3,"));
  EXPECT_THAT(csv, HasSubstr("skipped_repeat_3"));
  EXPECT_THAT(csv, AllOf(HasSubstr("# hopperflow"), HasSubstr("(commit "), HasSubstr("# command: ")));
  H5File h5 = H5File::OpenRead(out + "/campaign.h5");
  std::vector<hsize_t> dims;
  const std::vector<double> q = H5ReadDoubles(h5.id(), "/campaign/Q_grains_per_s", &dims);
  ASSERT_EQ(q.size(), 2u);
  EXPECT_EQ(H5GetStringAttribute(h5.id(), "/campaign/Q_grains_per_s", "unit"), "1/s");
  EXPECT_EQ(H5GetStringAttribute(h5.id(), "/campaign/W_B_mm", "unit"), "mm");
  EXPECT_TRUE(H5HasAttribute(h5.id(), "/", "git_commit"));
  // Law values 477 (1 + 0.29 exp(-1/1.3)) = 541.1 and 477 (1 + 0.29 exp(-10/1.3)) = 477.1 grains/s,
  // within the 0.8 % repeat scatter.
  EXPECT_NEAR(q[0], 541.1, 0.02 * 541.1);
  EXPECT_NEAR(q[1], 477.1, 0.02 * 477.1);
}


TEST(RateCli, UnitsOutputsAndCutLinesAreCheckedBeforeTheAnalysis) {
  test::ScratchDir dir("loadcell_cli_real");
  const std::string clean = CleanLog(dir);
  // The same log with its time stamps in ms (header time_ms): --time-unit s contradicts it.
  std::stringstream in(clean);
  std::string line, ms;
  while (std::getline(in, line)) {
    if (line.rfind("time_s,", 0) == 0) {
      ms += "time_ms,mass_g\n";
    } else if (!line.empty() && line[0] != '#') {
      const std::size_t comma = line.find(',');
      ms += std::to_string(std::lround(std::stod(line.substr(0, comma)) * 1000)) + line.substr(comma) + "\n";
    } else {
      ms += line + "\n";
    }
  }
  Write(dir / "ms.csv", ms);
  const test::CommandResult unit = test::RunHopper("rate " + (dir / "ms.csv") + " --time-unit s");
  EXPECT_EQ(unit.status, 2) << unit.err;
  EXPECT_THAT(unit.err, AllOf(HasSubstr("ms.csv:8:"), HasSubstr("--time-unit s contradicts"), HasSubstr("\"ms\""),
                              HasSubstr("\"time_ms\"")));  // line 8: the header, after 7 comment lines
  EXPECT_EQ(unit.out, "");
  EXPECT_EQ(test::RunHopper("rate " + (dir / "ms.csv") + " --time-unit ms").status, 0);

  // Two inputs with the same output name: an error naming both, before any file is analysed.
  std::filesystem::create_directories(dir / "a");
  std::filesystem::create_directories(dir / "b");
  Write(dir / "a/run1.csv", clean);
  Write(dir / "b/run1.csv", clean);
  const test::CommandResult dup =
      test::RunHopper("rate " + (dir / "a/run1.csv") + " " + (dir / "b/run1.csv") + " --out " + (dir / "out"));
  EXPECT_EQ(dup.status, 2) << dup.err;
  EXPECT_THAT(dup.err, AllOf(HasSubstr(dir / "a/run1.csv"), HasSubstr(dir / "b/run1.csv"), HasSubstr("files/run1.json")));
  EXPECT_EQ(dup.out, "");  // no summary line: nothing was analysed
  EXPECT_FALSE(std::filesystem::exists(dir / "out/files/run1.json"));

  // An output folder that cannot be created (a file is in the way): found before the analysis.
  Write(dir / "blocked", "a file, not a folder\n");
  const test::CommandResult blocked = test::RunHopper("rate " + (dir / "clean.csv") + " --out " + (dir / "blocked/out"));
  EXPECT_EQ(blocked.status, 2) << blocked.err;
  EXPECT_THAT(blocked.err, HasSubstr("blocked/out"));
  EXPECT_EQ(blocked.out, "");

  // The logger stopped in the middle of the last row: read up to the last complete line.
  // (the next row would be "<last time + 0.02>,<mass>"; only "<time>,4" of it was written).
  const std::size_t last_row = clean.rfind('\n', clean.size() - 2) + 1;
  const double last_time = std::stod(clean.substr(last_row, clean.find(',', last_row) - last_row));
  Write(dir / "cut.csv", clean + fmt::format("{:.3f},4", last_time + 0.02));
  const test::CommandResult cut = test::RunHopper("rate " + (dir / "cut.csv"));
  EXPECT_EQ(cut.status, 0) << cut.err;
  EXPECT_THAT(cut.err, AllOf(HasSubstr("cut.csv:"), HasSubstr("no line end")));
  EXPECT_THAT(cut.out, HasSubstr("Q = "));
}

// The summary line of `hopper rate` without the file name ("Q = ... samples, rms ...").
std::string SummaryAfterName(const std::string& out) {
  const std::size_t q = out.find(": Q = ");
  return q == std::string::npos ? "" : out.substr(q);
}

TEST(RateCli, FollowReadsALogThatIsStillBeingWrittenUntilItStops) {
  // A logger appends rows to a file while hopper rate --follow runs: the analysis waits until the
  // file has not changed for --follow-idle-s and gives the result of the complete log (without
  // --follow, the rows written so far). The writer starts once hopper has made its output folder
  // (created before the follow begins), then appends the log in 30 pieces over ~1.2 s, each
  // 40 ms after the last (the idle time, 1.5 s, is far longer).
  test::ScratchDir dir("loadcell_cli_follow");
  const std::string clean = CleanLog(dir);
  const test::CommandResult reference = test::RunHopper("rate " + (dir / "clean.csv"));
  ASSERT_EQ(reference.status, 0) << reference.err;
  const std::size_t header_end = clean.find("\ntime_s,") + 1;
  const std::size_t start = clean.find('\n', header_end + 200) + 1;  // header and a few rows
  Write(dir / "growing.csv", clean.substr(0, start));
  const std::string out = dir / "out";
  std::thread writer([&] {
    for (int wait = 0; wait < 3000 && !std::filesystem::exists(out + "/files"); ++wait)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    constexpr int kPieces = 30;
    const std::size_t piece = (clean.size() - start) / kPieces + 1;
    for (std::size_t at = start; at < clean.size(); at += piece) {
      std::this_thread::sleep_for(std::chrono::milliseconds(40));
      std::ofstream(dir / "growing.csv", std::ios::app | std::ios::binary) << clean.substr(at, piece);
    }
  });
  const test::CommandResult followed =
      test::RunHopper("rate " + (dir / "growing.csv") + " --follow --follow-idle-s 1.5 --out " + out);
  writer.join();
  EXPECT_EQ(followed.status, 0) << followed.err;
  EXPECT_THAT(followed.err, HasSubstr("stopped changing"));
  EXPECT_NE(SummaryAfterName(followed.out), "");
  EXPECT_EQ(SummaryAfterName(followed.out), SummaryAfterName(reference.out)) << followed.err;
  // A log that does not exist: exit 2; the follow options without --follow: an error.
  const test::CommandResult missing = test::RunHopper("rate " + (dir / "none.csv") + " --follow --follow-idle-s 1");
  EXPECT_EQ(missing.status, 2);
  EXPECT_THAT(missing.err, AllOf(HasSubstr("none.csv"), HasSubstr("cannot follow")));
  EXPECT_THAT(test::RunHopper("rate " + (dir / "clean.csv") + " --follow-idle-s 1").err, HasSubstr("need --follow"));
}

}  // namespace
}  // namespace hopper
