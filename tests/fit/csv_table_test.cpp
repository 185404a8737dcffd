// CSV reading for hopper fit: comments, header, quoted cells, and error messages that name the
// file, the line, the column and the value.
#include <gtest/gtest.h>

#include <string>

#include "core/error.hpp"
#include "fit/csv_table.hpp"

namespace hopper::fit {
namespace {

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(CsvTableTest, ReadsCommentsHeaderAndRows) {
  const CsvTable t = ParseCsvTable("# provenance: x\n# unit: mm\nD_mm,Q_grains_per_s,flags\n10, 120.5 ,\n\n"
                                   "12,1.5e2,\"clogged,partial\"\n",
                                   "t.csv");
  EXPECT_EQ(t.comments.size(), 2u);
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.lines[0], 4);
  EXPECT_EQ(t.lines[1], 6);
  EXPECT_DOUBLE_EQ(t.Number(0, t.Column("Q_grains_per_s")), 120.5);
  EXPECT_DOUBLE_EQ(t.Number(1, t.Column("Q_grains_per_s")), 150.0);
  EXPECT_EQ(t.rows[1][2], "clogged,partial");
  EXPECT_TRUE(t.IsEmpty(0, 2));
}

TEST(CsvTableTest, ErrorsNameFileLineColumnAndValue) {
  const CsvTable t = ParseCsvTable("D_mm,Q_grains_per_s\n10,4O1.2\n", "c.csv");
  EXPECT_EQ(ErrorOf([&] { t.Column("W_B_mm"); }), "c.csv: no column \"W_B_mm\" (columns are: D_mm, Q_grains_per_s)");
  EXPECT_EQ(ErrorOf([&] { t.Number(0, 1); }), "c.csv:2: column \"Q_grains_per_s\": \"4O1.2\" is not a finite number");
  const std::string wrong_count = ErrorOf([] { ParseCsvTable("a,b\n1,2\n1,2,3\n", "w.csv"); });
  EXPECT_NE(wrong_count.find("w.csv:3: 3 cells, expected 2"), std::string::npos) << wrong_count;
  EXPECT_NE(ErrorOf([] { ParseCsvTable("# only a comment\n", "e.csv"); }).find("e.csv: no header"), std::string::npos);
  EXPECT_NE(ErrorOf([] { ReadCsvTable("/nonexistent/dir/t.csv"); }).find("/nonexistent/dir/t.csv: cannot open"),
            std::string::npos);
  const CsvTable inf = ParseCsvTable("a\ninf\n", "i.csv");
  EXPECT_NE(ErrorOf([&] { inf.Number(0, 0); }).find("not a finite number"), std::string::npos);
}

}  // namespace
}  // namespace hopper::fit
