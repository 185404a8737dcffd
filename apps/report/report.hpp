// hopper report: the outputs of a study (load-cell campaign, width-law fits, simulations, a
// simulated sweep, a calibration, tracked videos, the speed-versus-error table) side by side in
// one self-contained HTML page, with report.json holding every number shown.
//
// Three named steps, one source file each:
//   1. inputs  (report_inputs.cpp):  find the parts by their file names and read them into a
//      ReportData — `json` becomes report.json, the arrays are what the figures plot;
//   2. figures (report_figures.cpp): write each figure's data file (report_files/<id>.dat, the
//      plotted points exactly) and gnuplot script (<id>.gp), run gnuplot (SVG terminal) as a
//      child process and keep the SVG (report_files/<id>.svg);
//   3. page    (report_html.cpp):    the HTML with inline CSS and the SVGs inlined.
// A part that is not there is recorded as missing (json["parts"][name]["status"] = "missing"
// with the reason) and named in the page; a figure without its data likewise.
//
//   hopper::report::ReportOptions o;  o.demo_dir = "out/demo";  o.out = "out/demo/report.html";
//   std::string why;  if (!o.Validate(&why)) throw hopper::InputError(why);
//   hopper::report::ReportData data = hopper::report::CollectInputs(o);
//   std::vector<hopper::report::Figure> figs = hopper::report::MakeFigures(data, files_dir, o.force);
//   std::string html = hopper::report::RenderHtml(data, figs);
#pragma once

#include <nlohmann/json.hpp>

#include <map>
#include <string>
#include <vector>

namespace hopper::report {

struct ReportOptions {
  std::string demo_dir;  // folder of scripts/demo: parts found by file name below it
  std::string lab_dir, fit_dir, sim_dir, sweep_dir, calibration_dir, video_dir, speed_dir;
  std::string out;       // report.html; report.json and report_files/ go beside it
  bool force = false;
  std::string gnuplot = "gnuplot";
  bool Validate(std::string* why) const;
};

// A coarse-grained map (row-major [iy * nx + ix]) of one quantity, in mm and the field's unit.
struct FieldMap {
  std::vector<double> x_mm, y_mm;
  std::vector<double> vy_m_s, packing_fraction;
};

// An outlet profile as stored by cg/profile_io.hpp (arrays by dataset name) + Janda ν.
struct ProfileArrays {
  std::map<std::string, std::vector<double>> columns;  // x_m, x_over_R, vy_m_s, ...
};

// A load-cell log of one run with its detected steady window.
struct Trace {
  std::string file;
  double D_mm = 0, W_B_mm = 0;
  int repeat = 0;
  std::vector<double> time_s, mass_g;
  double window_start_s = 0, window_end_s = 0;
  double Q_g_per_s = 0, Q_se_g_per_s = 0;
};

// Everything the report shows. `json` is written as report.json; the arrays feed the figures.
struct ReportData {
  nlohmann::json json;
  std::vector<ProfileArrays> sim_profiles;   // parallel to json["sim"]["runs"] (empty columns: none)
  std::vector<ProfileArrays> sim_transition; // ΔV(h) profiles, parallel to runs
  std::vector<FieldMap> sim_fields;          // parallel to runs (empty: none)
  std::vector<FieldMap> video_fields;        // parallel to json["video"]["clips"]
  std::vector<ProfileArrays> video_profiles; // /outlet_profile of tracks.h5, parallel to clips (empty: none)
  std::vector<Trace> traces;                 // one per lab configuration
  std::vector<std::vector<double>> posterior_samples;  // calibration.h5 /posterior/samples (thinned)
};

// Step 1. Throws InputError for a given folder that does not exist or an unreadable input.
ReportData CollectInputs(const ReportOptions& options);

struct Figure {
  std::string id;       // file stem in report_files/
  std::string title;
  std::string caption;  // where the data came from
  bool made = false;
  std::string missing;  // why not made (missing inputs)
  std::string svg;      // gnuplot's SVG, as written to report_files/<id>.svg
};

// Step 2. Figures in page order; adds json["figures"]. Throws std::runtime_error when gnuplot
// cannot be run or fails (its stderr in the message).
std::vector<Figure> MakeFigures(ReportData* data, const std::string& files_dir, const std::string& gnuplot,
                                bool force);

// Step 3. The page. `files_dir_name` is the folder name of the SVG copies relative to the page.
std::string RenderHtml(const ReportData& data, const std::vector<Figure>& figures);

// "476.2 ± 1.3": the value rounded to the standard error's second significant digit.
std::string FormatPm(double value, double se);
std::string FormatNumber(double value, int significant = 4);
std::string HtmlEscape(const std::string& text);
// The gnuplot SVG made fit for inlining in HTML: no XML prolog, no namespace URLs, ids prefixed
// with `prefix` (several figures in one page), xlink:href -> href.
std::string InlineSvg(const std::string& svg, const std::string& prefix, const std::string& title);

}  // namespace hopper::report
