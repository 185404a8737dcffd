// The project's CSV reader (core/csv_read.hpp): comments, header, quoted cells, other
// delimiters, the trimming, the delimiter/decimal words, and error messages that name the file,
// the line, the column and the value.
#include "core/csv_read.hpp"

#include <gtest/gtest.h>

#include <string>

#include "core/error.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

using test::InputErrorOf;

TEST(CsvRead, ReadsCommentsHeaderAndRows) {
  const CsvInput t = ParseCsvInput("# provenance: x\n# unit: mm\nD_mm,Q_grains_per_s,flags\n10, 120.5 ,\n\n"
                                   "12,1.5e2,\"clogged,partial\"\n",
                                   "t.csv");
  ASSERT_EQ(t.comments.size(), 2u);
  EXPECT_EQ(t.comments[1], "unit: mm");
  EXPECT_EQ(t.header_line, 3);
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_EQ(t.lines[0], 4);
  EXPECT_EQ(t.lines[1], 6);
  EXPECT_DOUBLE_EQ(t.Number(0, t.Column("Q_grains_per_s")), 120.5);
  EXPECT_DOUBLE_EQ(t.Number(1, t.Column("Q_grains_per_s")), 150.0);
  EXPECT_EQ(t.rows[1][2], "clogged,partial");
  EXPECT_TRUE(t.IsEmpty(0, 2));
  // CRLF line ends and blanks around cells are not part of the cells.
  const CsvInput crlf = ParseCsvInput("a,b\r\n 1\t, 2 \r\n", "crlf.csv");
  EXPECT_EQ(crlf.columns[1], "b");
  EXPECT_EQ(crlf.rows[0][0], "1");
  EXPECT_EQ(crlf.rows[0][1], "2");
}

TEST(CsvRead, SplitsQuotedCellsAtAnyDelimiter) {
  EXPECT_EQ(SplitCsvLine("a, \"b;c\" ,\"say \"\"hi\"\"\",", "x:1"),
            (std::vector<std::string>{"a", "b;c", "say \"hi\"", ""}));
  EXPECT_EQ(SplitCsvLine("1,5;2;\"x;y\"", "x:1", ';'), (std::vector<std::string>{"1,5", "2", "x;y"}));
  EXPECT_EQ(InputErrorOf([] { SplitCsvLine("a,\"b", "q.csv:4"); }), "q.csv:4: unterminated double quote");
  EXPECT_EQ(TrimBlanks(" \t x y \r\n"), "x y");
  EXPECT_EQ(TrimBlanks(" \t"), "");
}

TEST(CsvRead, ErrorsNameFileLineColumnAndValue) {
  const CsvInput t = ParseCsvInput("D_mm,Q_grains_per_s\n10,4O1.2\n", "c.csv");
  EXPECT_EQ(InputErrorOf([&] { t.Column("W_B_mm"); }), "c.csv: no column \"W_B_mm\" (columns are: D_mm, Q_grains_per_s)");
  EXPECT_EQ(InputErrorOf([&] { t.Number(0, 1); }), "c.csv:2: column \"Q_grains_per_s\": \"4O1.2\" is not a finite number");
  const std::string wrong_count = InputErrorOf([] { ParseCsvInput("a,b\n1,2\n1,2,3\n", "w.csv"); });
  EXPECT_NE(wrong_count.find("w.csv:3: 3 cells, expected 2"), std::string::npos) << wrong_count;
  EXPECT_NE(InputErrorOf([] { ParseCsvInput("# only a comment\n", "e.csv"); }).find("e.csv: no header"), std::string::npos);
  EXPECT_EQ(InputErrorOf([] { ParseCsvInput("a,,c\n", "h.csv"); }), "h.csv:1: header cell 2 is empty (expected a column name)");
  EXPECT_EQ(InputErrorOf([] { ParseCsvInput("a\n\"open\n", "u.csv"); }), "u.csv:2: unterminated double quote");
  EXPECT_NE(InputErrorOf([] { ReadCsvInput("/nonexistent/dir/t.csv"); }).find("/nonexistent/dir/t.csv: cannot open"),
            std::string::npos);
  const CsvInput inf = ParseCsvInput("a\ninf\n", "i.csv");
  EXPECT_NE(InputErrorOf([&] { inf.Number(0, 0); }).find("not a finite number"), std::string::npos);
  EXPECT_EQ(InputErrorOf([&] { ParseCsvInput("a\n\"1,5\"\n", "d.csv").Number(0, 0); }),
            "d.csv:2: column \"a\": \"1,5\" is not a finite number (decimal point is '.')");
}

// One vocabulary of delimiter and decimal words, for the manifests and the command line.
TEST(CsvRead, DelimiterAndDecimalWords) {
  EXPECT_EQ(CsvDelimiterFromWord("comma", "w"), ',');
  EXPECT_EQ(CsvDelimiterFromWord(";", "w"), ';');
  EXPECT_EQ(CsvDelimiterFromWord("semicolon", "w"), ';');
  EXPECT_EQ(CsvDelimiterFromWord("tab", "w"), '\t');
  EXPECT_EQ(CsvDelimiterFromWord("space", "w"), ' ');
  EXPECT_EQ(CsvDelimiterFromWord("blank", "w"), ' ');
  EXPECT_EQ(CsvDelimiterFromWord("auto", "w"), 0);
  EXPECT_EQ(CsvDelimiterFromWord("", "w"), 0);
  EXPECT_EQ(CsvDecimalFromWord("point", "w"), '.');
  EXPECT_EQ(CsvDecimalFromWord(",", "w"), ',');
  EXPECT_EQ(CsvDecimalFromWord("comma", "w"), ',');
  EXPECT_EQ(CsvDecimalFromWord("auto", "w"), 0);
  EXPECT_EQ(InputErrorOf([] { CsvDelimiterFromWord("pipe", "m.toml:4: delimiter"); }),
            "m.toml:4: delimiter = \"pipe\" is not one of: auto, comma, semicolon, tab, space");
  EXPECT_EQ(InputErrorOf([] { CsvDecimalFromWord("dot", "--decimal"); }),
            "--decimal = \"dot\" is not one of: auto, point ('.'), comma (',')");
  EXPECT_EQ(CsvDelimiterName('\t'), "tab");
  EXPECT_EQ(CsvDelimiterName(' '), "blanks");
  EXPECT_EQ(CsvDelimiterName(';'), "';'");
}

}  // namespace
}  // namespace hopper
