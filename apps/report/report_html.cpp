// Step 3 of hopper report: the page. One HTML file with inline CSS (a print stylesheet
// included) and the gnuplot SVGs inlined; no scripts, fonts or images and no external URL.
// Every number in a table comes from ReportData::json (report.json), formatted as value ± its
// standard error rounded to the error's second significant digit, with the unit in the header.
#include <fmt/format.h>

#include <cmath>
#include <regex>
#include <set>

#include "report/figure_builder.hpp"
#include "report/report.hpp"
#include "core/numbers.hpp"

namespace hopper::report {

using nlohmann::json;

std::string FormatNumber(double value, int significant) {
  if (!std::isfinite(value)) return "–";
  return fmt::format("{:.{}g}", value, significant);
}

std::string FormatPm(double value, double se) {
  if (!std::isfinite(value)) return "–";
  if (!std::isfinite(se) || !(se > 0)) return FormatNumber(value, 5);
  const int decimals = std::clamp(1 - static_cast<int>(std::floor(std::log10(se))), 0, 12);
  return fmt::format("{:.{}f} ± {:.{}f}", value, decimals, se, decimals);
}

// "471.4 … 483.0": both ends at the decimals FormatPm gives a value with this standard error.
std::string FormatRange(double low, double high, double se) {
  if (!std::isfinite(low) || !std::isfinite(high)) return "–";
  if (!std::isfinite(se) || !(se > 0)) return FormatNumber(low, 5) + " … " + FormatNumber(high, 5);
  const int decimals = std::clamp(1 - static_cast<int>(std::floor(std::log10(se))), 0, 12);
  return fmt::format("{:.{}f} … {:.{}f}", low, decimals, high, decimals);
}

std::string HtmlEscape(const std::string& text) {
  std::string s;
  for (char c : text) {
    switch (c) {
      case '&': s += "&amp;"; break;
      case '<': s += "&lt;"; break;
      case '>': s += "&gt;"; break;
      case '"': s += "&quot;"; break;
      default: s += c;
    }
  }
  return s;
}

std::string InlineSvg(const std::string& svg, const std::string& prefix, const std::string& title) {
  const std::size_t start = svg.find("<svg");
  std::string s = start == std::string::npos ? svg : svg.substr(start);
  s = std::regex_replace(s, std::regex(R"(\s+xmlns(:\w+)?=("[^"]*"|'[^']*'))"), "");
  s = std::regex_replace(s, std::regex("xlink:href="), "href=");
  std::set<std::string> ids;
  const std::regex id_re(R"(\bid\s*=\s*['"]([^'"]+)['"])");
  for (auto it = std::sregex_iterator(s.begin(), s.end(), id_re); it != std::sregex_iterator(); ++it) ids.insert((*it)[1]);
  s = std::regex_replace(s, std::regex(R"(\bid\s*=\s*(['"]))"), "id=$1" + prefix + "_");
  for (const std::string& id : ids) {
    for (const char* q : {"'", "\"", ")"}) {
      const std::string from = "#" + id + q, to = "#" + prefix + "_" + id + q;
      for (std::size_t p = s.find(from); p != std::string::npos; p = s.find(from, p + to.size())) s.replace(p, from.size(), to);
    }
  }
  const std::string t = "<title>Gnuplot</title>";
  if (const std::size_t p = s.find(t); p != std::string::npos) s.replace(p, t.size(), "<title>" + HtmlEscape(title) + "</title>");
  const std::size_t tag = s.find("<svg");
  if (tag != std::string::npos) s.insert(tag + 4, " role=\"img\" aria-label=\"" + HtmlEscape(title) + "\"");
  return s;
}

namespace {

const char* kCss = R"(
:root { --ink: #1b1f24; --muted: #5b6570; --line: #d0d5db; --band: #f4f6f8; --warn: #fff4e0; --warn-line: #e0a040; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--ink);
       max-width: 1120px; margin: 0 auto; padding: 1rem 1.2rem 3rem; line-height: 1.45; font-size: 15px; }
h1 { font-size: 1.7rem; margin: 0.6rem 0 0.2rem; }
h2 { font-size: 1.3rem; border-bottom: 2px solid var(--line); padding-bottom: 0.2rem; margin-top: 2.2rem; }
h3 { font-size: 1.05rem; margin: 1.2rem 0 0.4rem; }
p.meta, figcaption, .note { color: var(--muted); font-size: 0.9rem; }
nav ol { columns: 2; font-size: 0.92rem; }
nav a, a { color: #1f4e9a; }
figure { margin: 1rem 0; }
figure svg { width: 100%; height: auto; display: block; border: 1px solid var(--line); }
figcaption { margin-top: 0.35rem; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: 0.86rem; margin: 0.4rem 0 1rem; }
th, td { border: 1px solid var(--line); padding: 0.2rem 0.45rem; text-align: right; vertical-align: top; white-space: nowrap; }
td.t { white-space: normal; }
th { background: var(--band); text-align: center; }
td.t, th.t { text-align: left; }
td.hash, span.hash { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 0.72rem; word-break: break-all; text-align: left; }
td.file { width: 48%; min-width: 14em; } td.by { font-size: 0.78rem; word-break: break-word; }
.missing { background: var(--warn); border-left: 4px solid var(--warn-line); padding: 0.45rem 0.7rem; margin: 0.6rem 0; }
.found { color: #1e7b34; font-weight: 600; }
.absent { color: #a35a00; font-weight: 600; }
details pre { background: var(--band); padding: 0.5rem; overflow-x: auto; font-size: 0.78rem; }
code { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 0.85em; word-break: break-all; }
@media (max-width: 640px) { body { padding: 0.6rem; font-size: 14px; } nav ol { columns: 1; } h1 { font-size: 1.35rem; }
  figure .plot { overflow-x: auto; } figure svg { min-width: 760px; } }
@media print {
  body { max-width: none; padding: 0; font-size: 10pt; }
  nav { display: none; }
  a { color: inherit; text-decoration: none; }
  figure, table { page-break-inside: avoid; }
  h2 { page-break-after: avoid; }
  .scroll { overflow: visible; }
  figure svg { border: none; min-width: 0; }
}
)";

double G(const json& j, const char* k) { return JsonNumberAt(j, k); }
std::string Str(const json& j, const char* k) {
  if (!j.is_object() || !j.contains(k)) return "";
  if (j[k].is_string()) return j[k].get<std::string>();
  if (j[k].is_null()) return "";
  if (j[k].is_array()) {
    std::string s;
    for (const json& e : j[k]) s += std::string(s.empty() ? "" : "; ") + (e.is_string() ? e.get<std::string>() : e.dump());
    return s;
  }
  return j[k].dump();
}
std::string Td(const std::string& s) { return "<td>" + s + "</td>"; }
std::string TdT(const std::string& s) { return "<td class=\"t\">" + HtmlEscape(s) + "</td>"; }

class Page {
 public:
  void Add(const std::string& s) { html_ += s; html_ += '\n'; }
  void Missing(const std::string& what, const std::string& why) {
    Add(fmt::format("<div class=\"missing\"><strong>Missing: {}</strong> — {}</div>", HtmlEscape(what), HtmlEscape(why)));
  }
  void TableStart(const std::vector<std::string>& headers) {
    std::string s = "<div class=\"scroll\"><table><thead><tr>";
    for (const std::string& h : headers) s += "<th>" + HtmlEscape(h) + "</th>";
    Add(s + "</tr></thead><tbody>");
  }
  void TableEnd() { Add("</tbody></table></div>"); }
  std::string html_;
};

// A missing part named in the page where its section would be.
bool PartMissing(Page& page, const json& r, const std::string& part, const std::string& label) {
  const json& p = r["parts"][part];
  if (p.value("status", "") == "found") return false;
  page.Missing(label, p.value("reason", std::string("not found")));
  return true;
}

void FigureBlock(Page& page, const Figure& f, int number, const std::string& base) {
  if (!f.made) {
    page.Missing(fmt::format("figure {} ({})", number, f.title), f.missing);
    return;
  }
  page.Add(fmt::format("<figure id=\"fig-{}\">", f.id));
  page.Add("<div class=\"plot\">" + InlineSvg(f.svg, "f" + std::to_string(number), f.title) + "</div>");
  page.Add(fmt::format("<figcaption><strong>Figure {}. {}.</strong> {} Files: <code>{}/{}.svg</code>, data "
                       "<code>{}/{}.dat</code>, script <code>{}/{}.gp</code>.</figcaption>",
                       number, HtmlEscape(f.title), HtmlEscape(f.caption), base, f.id, base, f.id, base, f.id));
  page.Add("</figure>");
}

void CampaignTable(Page& page, const json& rows, const std::vector<std::string>& extra_columns) {
  std::vector<std::string> h = {"D (mm)", "W_B (mm)", "W (mm)", "d (mm)"};
  for (const std::string& c : extra_columns) h.push_back(c);
  for (const char* c : {"repeats used", "Q ± se (grains/s)", "95 % interval (grains/s)", "Q ± se (g/s)", "flags"}) h.push_back(c);
  page.TableStart(h);
  for (const json& row : rows) {
    std::string s = "<tr>" + Td(FormatNumber(G(row, "D_mm"))) + Td(FormatNumber(G(row, "W_B_mm"))) + Td(FormatNumber(G(row, "W_mm"))) +
                    Td(FormatNumber(G(row, "d_mm")));
    for (const std::string& c : extra_columns) s += Td(row.contains(c) && row[c].is_number() ? FormatNumber(row[c].get<double>()) : HtmlEscape(Str(row, c.c_str())));
    s += Td(fmt::format("{}/{}", FormatNumber(G(row, "n_used")), FormatNumber(G(row, "n_repeats"))));
    s += Td(FormatPm(G(row, "Q_grains_per_s"), G(row, "Q_se_grains_per_s")));
    s += Td(FormatRange(G(row, "Q_ci95_low_grains_per_s"), G(row, "Q_ci95_high_grains_per_s"), G(row, "Q_se_grains_per_s")));
    s += Td(FormatPm(G(row, "Q_g_per_s"), G(row, "Q_se_g_per_s"))) + TdT(Str(row, "flags"));
    page.Add(s + "</tr>");
  }
  page.TableEnd();
}

void FitTables(Page& page, const json& fits, const std::string& heading) {
  if (fits.empty()) return;
  page.Add("<h3>" + HtmlEscape(heading) + "</h3>");
  page.TableStart({"fit", "law", "parameter", "value ± σ", "95 % interval", "unit", "identifiable", "χ²/dof", "points"});
  for (const json& f : fits) {
    bool first = true;
    for (const json& p : f["parameters"]) {
      std::string s = "<tr>";
      s += first ? TdT(f.value("name", std::string())) + TdT(f.value("law", std::string())) : Td("") + Td("");
      s += TdT(p.value("name", std::string())) + Td(FormatPm(G(p, "value"), G(p, "sigma")) + (p.value("fixed", false) ? " (fixed)" : ""));
      s += Td(FormatRange(G(p, "ci95_low"), G(p, "ci95_high"), G(p, "sigma"))) + TdT(p.value("unit", std::string()));
      s += Td(p.value("identifiable", true) ? "yes" : "no");
      s += first ? Td(FormatNumber(G(f, "chi2_per_dof"), 3)) + Td(FormatNumber(G(f, "n_points"))) : Td("") + Td("");
      page.Add(s + "</tr>");
      first = false;
    }
  }
  page.TableEnd();
  page.Add("<p class=\"note\">Sources: ");
  for (const json& f : fits) page.Add("<code>" + HtmlEscape(f.value("file", std::string())) + "</code> ");
  page.Add("</p>");
}

void SimTable(Page& page, const json& runs) {
  page.TableStart({"run", "status", "D (mm)", "W_B (mm)", "grains", "simulated (s)", "Q ± se (grains/s)", "Q ± se (g/s)",
                   "Q from profile ± se (grains/s)", "φ_c ± se", "v_c ± se (m/s)", "Janda ν ± se", "H_Tr ± se (mm)", "wall (s)"});
  for (const json& run : runs) {
    const json f = run.value("fields", json::object());
    const json op = f.value("outlet_profile", json::object()), ja = f.value("janda", json::object()),
               th = f.value("transition_height", json::object());
    std::string s = "<tr>" + TdT(run.value("name", std::string())) + TdT(run.value("status", std::string()));
    s += Td(FormatNumber(G(run, "D_mm"))) + Td(FormatNumber(G(run, "W_B_mm"))) + Td(FormatNumber(G(run, "grains")));
    s += Td(FormatNumber(G(run, "simulated_s"))) + Td(FormatPm(G(run, "Q_grains_per_s"), G(run, "Q_se_grains_per_s")));
    s += Td(FormatPm(G(run, "Q_g_per_s"), G(run, "Q_se_g_per_s")));
    s += Td(FormatPm(G(f, "Q_profile_grains_per_s"), G(f, "Q_profile_se_grains_per_s")));
    s += Td(FormatPm(G(op, "phi_c"), G(op, "phi_c_se"))) + Td(FormatPm(G(op, "vy_c_m_s"), G(op, "vy_c_m_s_se")));
    s += Td(FormatPm(G(ja, "nu"), G(ja, "nu_se"))) + Td(FormatPm(G(th, "H_Tr_mm"), G(th, "H_Tr_se_mm")));
    s += Td(FormatNumber(G(run, "wall_s"), 3));
    page.Add(s + "</tr>");
  }
  page.TableEnd();
  for (const json& run : runs)
    if (!run.value("message", std::string()).empty())
      page.Add(fmt::format("<p class=\"note\">{}: {}</p>", HtmlEscape(run.value("name", std::string())), HtmlEscape(run.value("message", std::string()))));
}

void CalibrationTables(Page& page, const json& c) {
  page.TableStart({"parameter", "value ± σ", "95 % interval"});
  for (const json& p : c.value("parameters", json::array()))
    page.Add("<tr>" + TdT(p.value("name", std::string())) + Td(FormatPm(G(p, "value"), G(p, "sigma"))) +
             Td(FormatRange(G(p, "ci95_low"), G(p, "ci95_high"), G(p, "sigma"))) + "</tr>");
  page.TableEnd();
  std::string facts;
  for (const char* k : {"converged", "stop_reason", "dem_runs", "runs_executed", "runs_cached", "runs_steady"}) {
    if (!c.contains(k)) continue;
    const json& v = c[k];
    facts += fmt::format("{} = {}; ", k, v.is_array() ? std::to_string(v.size()) : (v.is_string() ? v.get<std::string>() : v.dump()));
  }
  if (c.contains("misfit_surface") && c["misfit_surface"].is_object()) {
    const json& m = c["misfit_surface"];
    if (m.contains("chi2_min") && m["chi2_min"].is_number())
      facts += fmt::format("misfit surface χ²_min = {}{}; ", FormatNumber(m["chi2_min"].get<double>(), 4),
                           m.contains("source") && m["source"].is_string() ? " (" + m["source"].get<std::string>() + ")" : "");
  }
  for (const char* k : {"confirmation", "confirmation_sweep"})
    if (c.contains(k) && c[k].is_object())
      for (const char* q : {"chi2", "dof", "chi2_per_dof", "p_value"})
        if (c[k].contains(q))
          facts += fmt::format("confirmation {} = {}; ", q, c[k][q].is_number() ? FormatNumber(c[k][q].get<double>(), 4) : c[k][q].dump());
  if (c.contains("identifiability")) {
    const json& id = c["identifiability"];
    facts += id.is_object() ? fmt::format("identifiable: {}{}; ", id.value("identifiable", false) ? "yes" : "no",
                                          id.value("note", std::string()).empty() ? "" : " (" + id.value("note", std::string()) + ")")
                            : "identifiability: " + id.dump() + "; ";
  }
  if (!facts.empty()) page.Add("<p class=\"note\">" + HtmlEscape(facts) + "</p>");
  if (const json* rows = c.contains("confirmation_rows") ? &c["confirmation_rows"] : nullptr) {
    page.Add("<h3>Confirmation sweep at the calibrated parameters</h3>");
    page.TableStart({"W_B (mm)", "simulated Q ± se (grains/s)", "lab Q ± se (grains/s)", "status"});
    for (const json& row : *rows)
      page.Add("<tr>" + Td(FormatNumber(G(row, "W_B_mm"))) + Td(FormatPm(G(row, "Q_grains_per_s"), G(row, "Q_se_grains_per_s"))) +
               Td(FormatPm(G(row, "Q_lab_grains_per_s"), G(row, "Q_lab_se_grains_per_s"))) + TdT(Str(row, "status")) + "</tr>");
    page.TableEnd();
  }
}

void VideoTable(Page& page, const json& clips) {
  page.TableStart({"clip", "look", "frames", "tracks", "beads per frame", "fps (1/s)", "mm per px", "Q ± se (grains/s)", "crossings", "fields"});
  for (const json& c : clips)
    page.Add("<tr>" + TdT(c.value("name", std::string())) + TdT(c.value("look", std::string())) + Td(FormatNumber(G(c, "frames"))) +
             Td(FormatNumber(G(c, "tracks"))) + Td(FormatNumber(G(c, "beads_per_frame"))) + Td(FormatNumber(G(c, "fps"))) +
             Td(FormatNumber(G(c, "mm_per_px"))) + Td(FormatPm(G(c, "Q_grains_per_s"), G(c, "Q_se_grains_per_s"))) +
             Td(FormatNumber(G(c, "crossings"))) + Td(c.value("has_fields", false) ? "yes" : "no") + "</tr>");
  page.TableEnd();
}

void Provenance(Page& page, const json& r) {
  page.Add("<h2 id=\"sec-provenance\">Provenance</h2>");
  const json& t = r["tool"];
  page.Add(fmt::format("<p>Made by <strong>{} {}</strong> (commit <code>{}</code>) at {} with <code>{}</code>.</p>",
                       HtmlEscape(Str(t, "name")), HtmlEscape(Str(t, "version")), HtmlEscape(Str(t, "git_commit")),
                       HtmlEscape(Str(r, "created_utc")), HtmlEscape(Str(r, "command"))));
  const json& m = r["machine"];
  page.Add(fmt::format("<p>Machine: host <code>{}</code>, CPU {}, {} cores, {}.</p>", HtmlEscape(Str(m, "hostname")),
                       HtmlEscape(Str(m, "cpu_model")), HtmlEscape(Str(m, "cores")), HtmlEscape(Str(m, "os"))));
  std::string libs;
  for (const auto& [k, v] : t["libraries"].items()) libs += k + " " + (v.is_string() ? v.get<std::string>() : v.dump()) + ", ";
  if (!libs.empty()) page.Add("<p class=\"note\">Libraries: " + HtmlEscape(libs.substr(0, libs.size() - 2)) + ".</p>");
  page.Add("<h3>Input files</h3>");
  // Three columns only (the path, its size, date and SHA-256 in one cell), so that long paths and
  // commands wrap instead of squeezing the path into a column of three letters.
  page.TableStart({"part", "file: path, bytes, modified (UTC), SHA-256", "written by (version, commit, date; command)"});
  for (const json& in : r["inputs"]) {
    const json pv = in.value("provenance", json::object());
    std::string by;
    if (!pv.empty())
      by = fmt::format("{} {} {}; {}", Str(pv, "version"), Str(pv, "git_commit"), Str(pv, "created_utc"), Str(pv, "command"));
    page.Add("<tr>" + TdT(Str(in, "part")) + "<td class=\"t file\"><code>" + HtmlEscape(Str(in, "path")) + "</code><br>" +
             HtmlEscape(Str(in, "bytes")) + " bytes, " + HtmlEscape(Str(in, "modified_utc")) + "<br><span class=\"hash\">" +
             HtmlEscape(Str(in, "sha256")) + "</span></td><td class=\"t by\">" + HtmlEscape(by) + "</td></tr>");
  }
  page.TableEnd();
  page.Add("<h3>Configurations</h3>");
  if (!r.contains("configs")) page.Add("<p class=\"note\">No input recorded its configuration text.</p>");
  const json configs = r.value("configs", json::object());
  for (const auto& [key, c] : configs.items()) {
    const std::size_t n = c.value("used_by", json::array()).size();
    page.Add(fmt::format("<details><summary><code>{}</code> (recorded by {} input file{}; SHA-256 of the text {})</summary><pre>{}</pre></details>",
                         HtmlEscape(Str(c, "config_path")), n, n == 1 ? "" : "s", key.substr(0, 12),
                         HtmlEscape(c.value("text", std::string()))));
  }
}

}  // namespace

std::string RenderHtml(const ReportData& data, const std::vector<Figure>& figs) {
  const json& r = data.json;
  Page page;
  auto fig = [&](const std::string& id) -> std::pair<const Figure*, int> {
    for (std::size_t i = 0; i < figs.size(); ++i)
      if (figs[i].id == id) return {&figs[i], static_cast<int>(i) + 1};
    return {nullptr, 0};
  };
  auto show = [&](const std::string& id) {
    const auto [f, n] = fig(id);
    if (f) FigureBlock(page, *f, n, HtmlEscape(r.value("files_dir", std::string("report_files"))));
  };
  page.Add("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">");
  page.Add("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">");
  page.Add("<title>" + HtmlEscape(Str(r, "title")) + " — hopperflow report</title>");
  page.Add(std::string("<style>") + kCss + "</style>\n</head>\n<body>");
  page.Add("<header><h1>" + HtmlEscape(Str(r, "title")) + "</h1>");
  page.Add(fmt::format("<p class=\"meta\">hopperflow {} (commit {}), made {} on {}. Every number here is also in "
                       "<code>report.json</code>; each figure's points are in <code>report_files/</code>.</p></header>",
                       HtmlEscape(Str(r["tool"], "version")), HtmlEscape(Str(r["tool"], "git_commit")), HtmlEscape(Str(r, "created_utc")),
                       HtmlEscape(Str(r["machine"], "hostname"))));
  page.Add("<nav><ol><li><a href=\"#sec-parts\">Parts of the study</a></li><li><a href=\"#sec-q\">Flow rate against W_B</a></li>"
           "<li><a href=\"#sec-collapse\">Collapse</a></li><li><a href=\"#sec-d\">Flow rate against D</a></li>"
           "<li><a href=\"#sec-profiles\">Outlet profiles</a></li><li><a href=\"#sec-fields\">Fields</a></li>"
           "<li><a href=\"#sec-htr\">Transition height</a></li><li><a href=\"#sec-calibration\">Calibration</a></li>"
           "<li><a href=\"#sec-traces\">Load-cell traces</a></li><li><a href=\"#sec-speed\">Speed versus error</a></li>"
           "<li><a href=\"#sec-provenance\">Provenance</a></li></ol></nav>");

  page.Add("<h2 id=\"sec-parts\">Parts of the study</h2>");
  page.TableStart({"part", "status", "where / why missing"});
  for (const auto& [name, p] : r["parts"].items()) {
    const bool found = p.value("status", "") == "found";
    page.Add("<tr>" + TdT(name) + "<td class=\"t\"><span class=\"" + (found ? "found\">found" : "absent\">missing") + "</span></td>" +
             "<td class=\"t\">" + (found ? "<code>" + HtmlEscape(Str(p, "path")) + "</code> (" + HtmlEscape(Str(p, "how")) + ")" : HtmlEscape(Str(p, "reason"))) +
             "</td></tr>");
  }
  page.TableEnd();

  page.Add("<h2 id=\"sec-q\">Flow rate against baffle length W_B</h2>");
  show("q_vs_wb");
  page.Add("<h3>Lab campaign</h3>");
  if (!PartMissing(page, r, "lab", "lab campaign")) {
    page.Add("<p class=\"note\">From <code>" + HtmlEscape(Str(r["lab"], "campaign_csv")) + "</code>: mean of the used repeats, se = sd/√n, 95 % t interval.</p>");
    CampaignTable(page, r["lab"]["configurations"], {});
  }
  if (!PartMissing(page, r, "fit", "width-law fits")) FitTables(page, r.value("fits", json::array()), "Width-law fits (hopper fit)");
  page.Add("<h3>Simulations</h3>");
  if (!PartMissing(page, r, "sim", "simulation runs")) SimTable(page, r["sim"]["runs"]);
  page.Add("<h3>Simulated sweep (uncalibrated)</h3>");
  if (!PartMissing(page, r, "sweep", "simulated sweep")) {
    std::vector<std::string> varied;
    for (const json& v : r["sweep"]["varied_columns"]) varied.push_back(v.get<std::string>());
    page.Add("<p class=\"note\">From <code>" + HtmlEscape(Str(r["sweep"], "dir")) + "/campaign.csv</code>" +
             (r["sweep"].contains("cases") ? fmt::format(" ({} cases in cases.csv)", r["sweep"]["cases"].size()) : std::string()) + ".</p>");
    CampaignTable(page, r["sweep"]["configurations"], varied);
  }

  page.Add("<h2 id=\"sec-collapse\">Collapse Q/Q<sub>0</sub> against W_B/d</h2>");
  show("collapse");
  json derived = json::array();
  for (const auto& [k, v] : r["derived_fits"].items()) {
    json f = v;
    f["name"] = k;
    derived.push_back(f);
  }
  FitTables(page, derived, "Fits made by the report (Ceres, fit/)");

  page.Add("<h2 id=\"sec-d\">Flow rate against outlet size D</h2>");
  show("q_vs_d");
  page.Add("<h2 id=\"sec-profiles\">Outlet profiles</h2>");
  show("outlet_profiles");
  page.Add("<h2 id=\"sec-fields\">Fields: simulation and video</h2>");
  show("fields");
  page.Add("<h3>Tracked videos</h3>");
  if (!PartMissing(page, r, "video", "tracked videos")) VideoTable(page, r["video"]["clips"]);
  page.Add("<h2 id=\"sec-htr\">Transition height</h2>");
  show("h_tr_vs_wb");
  page.Add("<h2 id=\"sec-calibration\">Calibration</h2>");
  if (!PartMissing(page, r, "calibration", "calibration")) {
    show("calibration");
    show("calibration_misfit");
    CalibrationTables(page, r["calibration"]);
  }
  page.Add("<h2 id=\"sec-traces\">Load-cell traces</h2>");
  show("loadcell_traces");
  page.Add("<h2 id=\"sec-speed\">Speed versus error of the engine</h2>");
  if (!PartMissing(page, r, "speed_vs_error", "speed-versus-error table")) {
    const json& t = r["speed_vs_error"];
    page.Add("<p class=\"note\">From <code>" + HtmlEscape(Str(t, "file")) + "</code> (hopper study speed-error).</p>");
    std::vector<std::string> h;
    for (const json& c : t["columns"]) h.push_back(c.get<std::string>());
    page.TableStart(h);
    for (const json& row : t["rows"]) {
      std::string s = "<tr>";
      for (const json& c : row) s += TdT(c.get<std::string>());
      page.Add(s + "</tr>");
    }
    page.TableEnd();
  }
  Provenance(page, r);
  page.Add("</body>\n</html>");
  return page.html_;
}

}  // namespace hopper::report
