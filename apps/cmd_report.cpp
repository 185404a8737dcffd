// hopper report: simulation versus experiment in one self-contained HTML page (docs/report.md).
//
//   hopper report out/demo                       (parts found by file name in the demo folder;
//                                                 writes out/demo/report.html)
//   hopper report --lab DIR --sim DIR [--fit DIR] [--sweep DIR] [--calibration DIR] [--video DIR]
//                 [--speed DIR] --out report.html [--force]
// Writes report.html, report.json (every number shown, the parts found and missing, the inputs
// with their SHA-256) and report_files/<figure>.{svg,dat,gp} beside it. A part that is not
// there is named as missing in the page and in report.json. Exit status 0 when the page was
// written (even with parts missing), 2 for bad input (a given folder missing, an unreadable
// input file, an existing output without --force).
#include <fmt/format.h>

#include <filesystem>
#include <memory>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "report/report.hpp"

namespace hopper::apps {

namespace {

namespace fs = std::filesystem;

void RunReport(report::ReportOptions o, AppContext& context) {
  if (o.out.empty() && !o.demo_dir.empty()) o.out = (fs::path(o.demo_dir) / "report.html").string();
  std::string why;
  if (!o.Validate(&why)) throw InputError("hopper report: " + why);
  const fs::path html = o.out;
  const fs::path dir = html.parent_path().empty() ? fs::path(".") : html.parent_path();
  const fs::path json_path = dir / "report.json";
  const fs::path files = dir / (html.stem().string() + "_files");
  // Every output is checked before any work.
  CheckOutputWritable(html.string(), o.force);
  CheckOutputWritable(json_path.string(), o.force);
  if (fs::exists(files) && !o.force)
    throw InputError(fmt::format("{} exists (figures of an earlier report); give --force to overwrite", files.string()));
  fs::create_directories(dir);

  report::ReportData data = report::CollectInputs(o);                                          // step 1
  const std::vector<report::Figure> figs = report::MakeFigures(&data, files.string(), o.gnuplot, o.force);  // step 2
  data.json["files_dir"] = files.filename().string();
  const std::string page = report::RenderHtml(data, figs);                                     // step 3
  WriteJsonAtomic(json_path.string(), data.json, o.force);
  WriteTextAtomic(html.string(), page, o.force);

  int made = 0;
  std::string missing;
  for (const report::Figure& f : figs) made += f.made ? 1 : 0;
  for (const auto& [name, p] : data.json["parts"].items())
    if (p.value("status", "") != "found") missing += std::string(missing.empty() ? "" : ", ") + name;
  LogInfo("report: {} of {} figures, parts missing: {}; wrote {}, {} and {}/", made, figs.size(),
          missing.empty() ? "none" : missing, html.string(), json_path.string(), files.string());
  (void)context;
}

}  // namespace

void RegisterReport(CLI::App& app, AppContext& context) {
  auto o = std::make_shared<report::ReportOptions>();
  CLI::App* cmd = app.add_subcommand(
      "report",
      "simulation versus experiment in one self-contained HTML page (inline SVG figures by gnuplot, report.json with "
      "every number, report_files/ with each figure's SVG, data and script); missing parts are named as missing");
  cmd->add_option("demo", o->demo_dir,
                  "folder of scripts/demo (out/demo): the parts are found there by their file names; default --out "
                  "DEMO/report.html");
  cmd->add_option("--demo", o->demo_dir, "the same as the positional folder");
  cmd->add_option("--lab", o->lab_dir, "load-cell campaign: the --out folder of hopper rate --manifest (campaign.csv, files/)");
  cmd->add_option("--fit", o->fit_dir, "folder of hopper fit JSON files (width.json, ...)");
  cmd->add_option("--sim", o->sim_dir, "folder of hopper sim outputs (results.json within two levels) or of a hopper sweep");
  cmd->add_option("--sweep", o->sweep_dir, "the --out folder of hopper sweep (campaign.csv, cases.csv, sweep.json)");
  cmd->add_option("--calibration", o->calibration_dir, "the --out folder of hopper calibrate (calibration.json)");
  cmd->add_option("--video", o->video_dir, "folder of hopper track outputs (*tracks.h5 below it)");
  cmd->add_option("--speed", o->speed_dir, "the --out folder of hopper study speed-error (table.md)");
  cmd->add_option("--out", o->out, "the page, NAME.html (report.json and NAME_files/ beside it)");
  cmd->add_option("--gnuplot", o->gnuplot, "the gnuplot program")->capture_default_str();
  cmd->add_flag("--force", o->force, "overwrite an existing report");
  cmd->callback([o, &context] { RunReport(*o, context); });
}

}  // namespace hopper::apps
