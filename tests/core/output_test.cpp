// Outputs are atomic (temporary name, then rename) and never overwrite without force.
#include "core/output.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.hpp"
#include "core/log.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

std::string Slurp(const std::string& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

TEST(Output, RefusesToOverwriteWithoutForce) {
  test::ScratchDir dir("output_force");
  const std::string path = dir / "a.json";
  WriteJsonAtomic(path, {{"q", 1}}, false);
  EXPECT_THROW(WriteJsonAtomic(path, {{"q", 2}}, false), InputError);
  EXPECT_NE(Slurp(path).find("1"), std::string::npos);
  WriteJsonAtomic(path, {{"q", 2}}, true);
  EXPECT_NE(Slurp(path).find("2"), std::string::npos);
}

TEST(Output, UncommittedOutputLeavesNothing) {
  test::ScratchDir dir("output_uncommitted");
  const std::string path = dir / "b.h5";
  std::string temp;
  {
    AtomicOutput out(path, false);
    temp = out.temp_path();
    std::ofstream(temp) << "partial";
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(temp));
}

TEST(Output, CsvHasCommentsHeaderAndRows) {
  test::ScratchDir dir("output_csv");
  CsvTable t;
  t.comments = {"unit: grains/s"};
  t.columns = {"D_mm", "Q_grains_per_s"};
  t.rows = {{CsvNumber(18), CsvNumber(477.25)}};
  WriteCsvAtomic(dir / "t.csv", t, false);
  EXPECT_EQ(Slurp(dir / "t.csv"), "# unit: grains/s\nD_mm,Q_grains_per_s\n18,477.25\n");
}

TEST(Output, CreatesParentDirectories) {
  test::ScratchDir dir("output_parents");
  WriteTextAtomic(dir / "x/y/z.txt", "ok", false);
  EXPECT_EQ(Slurp(dir / "x/y/z.txt"), "ok");
}

TEST(Log, SinkIsReplaceableAndThresholdFilters) {
  test::LogCapture capture;
  const LogLevel old = GetLogThreshold();
  SetLogThreshold(LogLevel::kWarning);
  LogInfo("hidden {}", 1);
  LogWarning("shown {}", 2);
  SetLogThreshold(old);
  EXPECT_FALSE(capture.Contains("hidden"));
  EXPECT_TRUE(capture.Contains("shown 2"));
}

}  // namespace
}  // namespace hopper
