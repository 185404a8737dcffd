// Internal to hopper report's figures: a figure under construction (data blocks + gnuplot
// commands) and its rendering through gnuplot (report_figures.cpp describes the file layout).
#pragma once

#include <nlohmann/json.hpp>

#include <array>
#include <string>
#include <vector>

#include "report/report.hpp"

namespace hopper::report {


// One block of a figure's data file (gnuplot `index`).
struct Block {
  Block(std::string what_, std::vector<std::string> columns_) : what(std::move(what_)), columns(std::move(columns_)) {}
  std::string what;
  std::vector<std::string> columns;
  std::vector<std::vector<double>> rows;
  bool scanlines = false;  // a grid for `with image`: a blank line after each row of cells
  int row_length = 0;
};

class Builder {
 public:
  Builder(std::string id, std::string title, int width, int height);
  // Adds a block; returns its gnuplot index, or -1 (nothing added) when it has no rows.
  int Add(Block b);
  void Script(const std::string& s);
  bool empty() const { return blocks_.empty(); }
  Figure& fig() { return fig_; }
  Figure Missing(const std::string& why);
  // Writes <id>.dat and <id>.gp into dir, runs gnuplot there, keeps <id>.svg.
  Figure Render(const std::string& dir, const std::string& gnuplot);

 private:
  std::string DataText() const;
  Figure fig_;
  int width_, height_;
  std::vector<Block> blocks_;
  std::string script_;
};

// Text for a single-quoted gnuplot string in enhanced mode: _ ^ { } @ & ~ taken literally.
std::string Gp(const std::string& text);
// A path as shown in captions: relative to the report's folder when below it.
std::string Shown(const nlohmann::json& report, const std::string& path);

// Helpers over the report data (report_figures.cpp).
const nlohmann::json* PrimaryWidthFit(const nlohmann::json& report);  // width.json, else the first width fit
std::array<double, 3> Params(const nlohmann::json& fit);             // parameter values in law order
std::string ParamText(const nlohmann::json& fit, const std::string& name, const std::string& symbol);  // "β_1 = 0.30 ± 0.01"
std::vector<double> QRow(const nlohmann::json& row, double x);        // {x, Q, ci95 low, ci95 high, se}
double GrainOf(const nlohmann::json& rows);                           // d_mm of the first row that has one
std::string DList(const nlohmann::json& rows);                        // the distinct D_mm, "18, 20"
const nlohmann::json* CalibrationRows(const nlohmann::json& report);  // rows of the confirmation sweep

}  // namespace hopper::report
