// hopper report end to end on synthetic study outputs with known numbers: the values in
// report.json equal those of the input files, the figures' data files hold the plotted points
// (lab points, residuals against the law computed here, the raw load-cell log, the calibration
// design points), a width law fitted by the report to exact sweep data returns the generating
// parameters, missing parts are named, and the page renders in real headless Chromium with
// every figure present, no broken or external reference and no console error.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "cg/coarse_graining.hpp"
#include "cg/profile_io.hpp"
#include "core/h5.hpp"
#include "core/hash.hpp"
#include "exp/video/outlet_profile.hpp"
#include "exp/video/synthetic.hpp"
#include "test_util.hpp"

namespace hopper {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

void Write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream f(p);
  f << text;
}
std::string Read(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// Blocks of a figure's data file: "# [index k] what", a column line, rows of numbers.
struct DatBlock {
  std::string what;
  std::vector<std::vector<double>> rows;
};
std::vector<DatBlock> ReadDat(const fs::path& p) {
  std::vector<DatBlock> blocks;
  std::ifstream f(p);
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("# [index", 0) == 0) {
      blocks.push_back({line.substr(line.find(']') + 2), {}});
      continue;
    }
    if (line.empty() || line[0] == '#' || blocks.empty()) continue;
    std::stringstream ss(line);
    std::vector<double> row;
    std::string cell;
    while (ss >> cell) row.push_back(cell == "NaN" ? NAN : std::stod(cell));
    blocks.back().rows.push_back(row);
  }
  return blocks;
}
const DatBlock* Find(const std::vector<DatBlock>& blocks, const std::string& start) {
  for (const DatBlock& b : blocks)
    if (b.what.rfind(start, 0) == 0) return &b;
  return nullptr;
}

// The known inputs.
const double kWb[] = {2, 6, 20, 40};
const double kQ[] = {540.5, 490.25, 476.0, 475.5};
const double kSe[] = {2.5, 1.5, 1.0, 1.25};
const double kQ0 = 476.0, kBeta1 = 0.3, kBeta2 = 1.3, kD = 2.0;  // lab width.json
const double kSweepQ0 = 300, kSweepB1 = 0.25, kSweepB2 = 1.2;       // exact sweep data
const double kGrainMassKg = 3.2e-5;                                  // the simulation's mean grain mass
// The misfit surface of the calibration: a known quadratic chi2 = chi2_min + ((a - 0.45)/0.02)^2
// + ((b - 0.3)/0.03)^2 on a 29 x 21 grid, so the contours Delta chi2 = 2.30 and 6.18 are ellipses.
const double kChi2Min = 1.5;
double Chi2(double a, double b) { return kChi2Min + std::pow((a - 0.45) / 0.02, 2) + std::pow((b - 0.3) / 0.03, 2); }
double GridA(int i) { return 0.38 + 0.005 * i; }  // i < 29
double GridB(int j) { return 0.20 + 0.01 * j; }   // j < 21

// Writes a synthetic study under `root` (lab, fit, sim with HDF5, sweep, calibration, speed;
// no video).
void WriteStudy(const fs::path& root) {
  std::string csv =
      "# synthetic campaign for report_test\nD_mm,W_B_mm,W_mm,d_mm,n_repeats,n_used,Q_grains_per_s,Q_se_grains_per_s,"
      "Q_sd_grains_per_s,Q_ci95_low_grains_per_s,Q_ci95_high_grains_per_s,Q_g_per_s,Q_se_g_per_s,flags\n";
  for (int i = 0; i < 4; ++i)
    csv += fmt::format("18,{},{},2,5,5,{},{},{},{},{},{},{},{}\n", kWb[i], 2 * kWb[i] + 18, kQ[i], kSe[i], kSe[i] * 2.236,
                       kQ[i] - 7, kQ[i] + 7, kQ[i] * 0.0327, kSe[i] * 0.0327, i == 1 ? "outlier_repeat_3" : "");
  Write(root / "lab/campaign.csv", csv);
  // One log (1001 samples, fewer than the 1500 the report keeps, so every sample is plotted).
  std::string log = "time_s,mass_g\n";
  for (int i = 0; i <= 1000; ++i) {
    const double t = 0.02 * i;
    log += fmt::format("{:.2f},{:.3f}\n", t, 200 + (t > 2 ? 15.5 * (t - 2) : 0) + 0.1 * std::sin(7.0 * i));
  }
  Write(root / "logs/run1.csv", log);
  json run = {{"file", (root / "logs/run1.csv").string()},
              {"configuration", {{"D_mm", 18}, {"W_B_mm", 2}, {"repeat", 1}}},
              {"Q_g_per_s", 15.5},
              {"Q_se_g_per_s", 0.02},
              {"Q_grains_per_s", 474.0},
              {"Q_se_grains_per_s", 0.6},
              {"window_s", {3.0, 18.5}},
              {"flags", json::array()}};
  Write(root / "lab/files/run1.json", run.dump());
  json p = json::array();
  for (auto [n, v, s] : {std::tuple{"Q0", kQ0, 0.8}, std::tuple{"beta1", kBeta1, 0.01}, std::tuple{"beta2", kBeta2, 0.06}})
    p.push_back({{"name", n}, {"unit", "1"}, {"value", v}, {"sigma", s}, {"ci95_low", v - 2 * s}, {"ci95_high", v + 2 * s}});
  Write(root / "fit/width.json",
        json{{"law", "width"}, {"parameters", p}, {"chi2_per_dof", 1.1}, {"n_points", 4}, {"converged", true}}.dump());
  // A simulation with results.h5: outlet profile, transition height, fields.
  json res = {{"scene", "synthetic"}, {"status", "steady"}, {"Q_grains_per_s", 250.5}, {"Q_se_grains_per_s", 5.25},
              {"Q_ci95_grains_per_s", {240.0, 261.0}}, {"Q_se_dof", 30.0}, {"Q_se_method", "blocking"},
              {"window_s", {0.5, 2.0}}, {"Q_g_per_s", 8.0}, {"Q_se_g_per_s", 0.17}, {"Q_ci95_g_per_s", {7.7, 8.3}},
              {"grains", 900}, {"simulated_s", 2.0}, {"mean_grain_mass_kg", kGrainMassKg},
              {"geometry", {{"outlet_mm", 10}, {"baffle_length_mm", 10}, {"width_mm", 30}, {"diameter_mm", 2}}},
              {"fields",
               {{"outlet_profile", {{"phi_c", 0.8}, {"phi_c_se", 0.01}, {"vy_c_m_s", -0.2}, {"vy_c_m_s_se", 0.004}}},
                {"janda", {{"ok", true}, {"nu", 2.5}, {"nu_se", 0.1}}},
                {"transition_height", {{"ok", true}, {"H_Tr_mm", 12.5}, {"H_Tr_se_mm", 1.5}}}}}};
  Write(root / "sim/run1/results.json", res.dump());
  {
    H5File h5 = H5File::Create((root / "sim/run1/results.h5").string());
    cg::OutletProfile op;
    op.centre_x_m = 0.015;
    op.radius_m = 0.005;
    op.phi_c = 0.8;
    op.vy_c_m_s = -0.2;
    for (int i = 0; i <= 20; ++i) {
      const double xr = -1 + 0.1 * i, s = std::sqrt(std::max(0.0, 1 - xr * xr));
      op.x_m.push_back(0.015 + 0.005 * xr);
      op.x_over_R.push_back(xr);
      op.phi.push_back(0.8 * std::pow(s * s, 0.4));
      op.phi_se.push_back(0.01);
      op.vy_m_s.push_back(-0.2 * s);
      op.vy_m_s_se.push_back(0.004);
      op.flux_kg_m_s.push_back(-0.2 * s * 0.8 * std::pow(s * s, 0.4) * 10);
      op.flux_kg_m_s_se.push_back(0.02);
      op.phi_over_phi_c.push_back(op.phi.back() / 0.8);
      op.v_over_v_c.push_back(s);
    }
    cg::WriteOutletProfile(h5.id(), "/outlet_profile", op, nullptr);
    cg::TransitionHeight th;
    th.ok = true;
    th.height_m = 0.0125;
    for (int i = 0; i < 6; ++i) {
      th.y_m.push_back(0.0025 + 0.005 * i);
      th.dv_m_s.push_back(0.1 * std::exp(-i / 1.5));
      th.dv_m_s_se.push_back(0.005);
    }
    cg::WriteTransitionHeight(h5.id(), "/transition_height", th);
    cg::Fields f;
    f.grid.nx = 6;
    f.grid.ny = 10;
    f.grid.dx_m = f.grid.dy_m = 0.005;
    const std::size_t n = f.grid.cells();
    for (auto* v : {&f.density_kg_m2, &f.density_kg_m2_se, &f.packing_fraction, &f.packing_fraction_se, &f.vx_m_s, &f.vx_m_s_se,
                    &f.vy_m_s, &f.vy_m_s_se, &f.kinetic_stress_xx_N_m, &f.kinetic_stress_xx_N_m_se, &f.kinetic_stress_xy_N_m,
                    &f.kinetic_stress_xy_N_m_se, &f.kinetic_stress_yy_N_m, &f.kinetic_stress_yy_N_m_se,
                    &f.contact_stress_xx_N_m, &f.contact_stress_xx_N_m_se, &f.contact_stress_xy_N_m,
                    &f.contact_stress_xy_N_m_se, &f.contact_stress_yx_N_m, &f.contact_stress_yx_N_m_se,
                    &f.contact_stress_yy_N_m, &f.contact_stress_yy_N_m_se, &f.contact_force_N, &f.contact_force_N_se})
      v->assign(n, 0.0);
    for (std::size_t k = 0; k < n; ++k) {
      f.vy_m_s[k] = -0.01 * static_cast<double>(k % 6) - 0.02 * static_cast<double>(9 - k / 6);
      f.packing_fraction[k] = 0.5 + 0.03 * static_cast<double>(k / 6);
    }
    cg::WriteFields(h5.id(), "/fields", f);
  }
  // Sweep: exact width-law data at D = 10 mm, one varied key held at one value.
  std::string sw =
      "D_mm,W_B_mm,W_mm,d_mm,n_repeats,n_used,Q_grains_per_s,Q_se_grains_per_s,Q_sd_grains_per_s,Q_ci95_low_grains_per_s,"
      "Q_ci95_high_grains_per_s,Q_g_per_s,Q_se_g_per_s,flags,contact.plate_friction\n";
  for (double wb : {1.0, 2.0, 4.0, 8.0, 16.0, 32.0}) {
    const double q = kSweepQ0 * (1 + kSweepB1 * std::exp(-wb / (kSweepB2 * kD)));
    sw += fmt::format("10,{},{},2,2,2,{:.12g},2,2.8,{:.12g},{:.12g},{:.12g},0.07,,0.3\n", wb, 2 * wb + 10, q, q - 25, q + 25, q * 0.0327);
  }
  Write(root / "sweep/campaign.csv", sw);
  Write(root / "sweep/cases.csv", "case_hash,W_B_mm,seed,status,Q_grains_per_s,Q_se_grains_per_s\nabc,1,1,steady,373,2\n");
  Write(root / "sweep/sweep.json", json{{"n_cases", 12}}.dump());
  // Calibration.
  json cal = {
      {"parameters",
       {{{"name", "contact.friction"}, {"value", 0.45}, {"sigma", 0.02}, {"ci95_low", 0.41}, {"ci95_high", 0.49}},
        {{"name", "contact.wall_friction"}, {"value", 0.3}, {"sigma", 0.03}, {"ci95_low", 0.24}, {"ci95_high", 0.36}}}},
      {"correlation", {{"matrix", {{1.0, -0.4}, {-0.4, 1.0}}}}},
      {"dem_runs", 3},
      {"runs",
       {{{"iteration", 0}, {"theta", {0.4, 0.2}}, {"W_B_mm", 2}, {"Q_grains_per_s", 380}, {"status", "steady"}, {"chi2", 4.0}},
        {{"iteration", 0}, {"theta", {0.5, 0.35}}, {"W_B_mm", 4}, {"Q_grains_per_s", 350}, {"status", "steady"}, {"chi2", nullptr}},
        {{"iteration", 1}, {"theta", {0.45, 0.3}}, {"W_B_mm", 2}, {"Q_grains_per_s", 372}, {"status", "steady"}, {"chi2", 2.5}}}},
      {"history",
       {{{"iteration", 0}, {"theta_star", {0.42, 0.25}}, {"sigma_laplace", {0.05, 0.06}}, {"log_posterior", -20.0}},
        {{"iteration", 1}, {"theta_star", {0.45, 0.3}}, {"sigma_laplace", {0.02, 0.03}}, {"log_posterior", -3.5}}}},
      {"posterior", {{"samples", 3}}},
      {"confirmation",
       {{"done", true}, {"W_B_mm", {2, 8}}, {"Q_grains_per_s", {372.5, 312.0}}, {"Q_se_grains_per_s", {3, 2.5}},
        {"status", {"steady", "steady"}}, {"chi2", 3.2}, {"dof", 2}, {"p_value", 0.2}}}};
  {
    fs::create_directories(root / "calibration");
    H5File h5 = H5File::Create((root / "calibration/calibration.h5").string());
    H5WriteDoubles(h5.id(), "/posterior/samples", {0.44, 0.31, 0.46, 0.29, 0.45, 0.32}, {3, 2}, "1");
  }
  // The same calibration without a misfit surface (the second, smaller report names it missing).
  Write(root / "calibration_no_surface/calibration.json", cal.dump());
  json surface = {{"parameters", {"contact.friction", "contact.wall_friction"}}, {"chi2_min", kChi2Min}, {"source", "test quadratic"}};
  for (int i = 0; i < 29; ++i) surface["x"].push_back(GridA(i));
  for (int j = 0; j < 21; ++j) {
    surface["y"].push_back(GridB(j));
    json row = json::array();
    for (int i = 0; i < 29; ++i) row.push_back(Chi2(GridA(i), GridB(j)));
    surface["chi2"].push_back(row);
  }
  cal["misfit_surface"] = surface;
  Write(root / "calibration/calibration.json", cal.dump());
  // A tracked video's outlet profile: the profile from tracks of the kinematic flow's exact beads
  // (exp/video/outlet_profile.hpp), written in the tracks.h5 layout.
  {
    video::KinematicOptions k;
    k.width_px = 160, k.height_px = 100;
    const video::KinematicFlow flow(k, 4);
    const double m_per_px = 2e-3 / 12.0;
    video::OutletProfileOptions o{20 * m_per_px, 2e-3, 40 * m_per_px, 120 * m_per_px, 2.04e-3, 2e-3, 1000.0};
    video::OutletProfileAccumulator acc(o);
    for (int f = 0; f < 400; ++f) {
      const video::TruthFrame t = flow.At(f);
      video::TrackRows rows;
      rows.frame = f;
      for (std::size_t i = 0; i < t.size(); ++i) {
        rows.track_id.push_back(t.id[i]);
        rows.x_m.push_back(t.x_px[i] * m_per_px);
        rows.y_m.push_back((k.height_px - 1 - t.y_px[i]) * m_per_px);
        rows.vy_m_s.push_back(-t.vy_px_frame[i] * m_per_px * 1000.0 * (1.0 + 0.01 * std::sin(static_cast<double>(t.id[i]))));
      }
      rows.x_px = rows.y_px = rows.vx_m_s = rows.confidence = std::vector<double>(rows.track_id.size(), 0.0);
      acc.Push(rows);
    }
    fs::create_directories(root / "video");
    H5File h5 = H5File::Create((root / "video/kinematic_tracks.h5").string());
    video::WriteOutletProfileH5(h5.id(), "/outlet_profile", acc.Result());
  }
  Write(root / "speed/table.md", "# speed\n\n| run | dt (s) | Q ± σ_Q (grains/s) |\n|---|---|---|\n| dt1e-6 | 1e-6 | 941.6 ± 3.7 |\n| dt2e-6 | 2e-6 | 936.0 ± 3.5 |\n");
}

class Report : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new test::ScratchDir("report_test");
    WriteStudy(root_->path());
    const fs::path r = root_->path();
    const test::CommandResult c = test::RunHopper(
        fmt::format("-q report --lab {0}/lab --fit {0}/fit --sim {0}/sim --sweep {0}/sweep --calibration {0}/calibration "
                    "--speed {0}/speed --out {0}/out/report.html",
                    r.string()));
    status_ = c.status;
    err_ = c.err;
    if (c.status == 0) report_ = json::parse(Read(r / "out/report.json"));
    // A smaller study: the simulation beside a tracked video, a calibration without a misfit surface.
    const test::CommandResult c2 = test::RunHopper(
        fmt::format("-q report --sim {0}/sim --video {0}/video --calibration {0}/calibration_no_surface --out {0}/out2/report.html",
                    r.string()));
    status2_ = c2.status;
    err2_ = c2.err;
    if (c2.status == 0) report2_ = json::parse(Read(r / "out2/report.json"));
  }
  static void TearDownTestSuite() {
    if (std::getenv("HOPPER_KEEP_REPORT_TEST")) return;  // keep test_scratch/report_test to look at the page
    delete root_;
    root_ = nullptr;
  }
  static fs::path Out() { return root_->path() / "out"; }
  static test::ScratchDir* root_;
  static int status_, status2_;
  static std::string err_, err2_;
  static json report_, report2_;
};
test::ScratchDir* Report::root_ = nullptr;
int Report::status_ = -1, Report::status2_ = -1;
std::string Report::err_, Report::err2_;
json Report::report_, Report::report2_;

TEST_F(Report, NumbersInReportJsonEqualTheInputs) {
  ASSERT_EQ(status_, 0) << err_;
  const json& lab = report_["lab"]["configurations"];
  ASSERT_EQ(lab.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(lab[i]["W_B_mm"].get<double>(), kWb[i]);
    EXPECT_EQ(lab[i]["Q_grains_per_s"].get<double>(), kQ[i]);
    EXPECT_EQ(lab[i]["Q_se_grains_per_s"].get<double>(), kSe[i]);
  }
  EXPECT_EQ(lab[1]["flags"], "outlier_repeat_3");
  ASSERT_EQ(report_["fits"].size(), 1u);
  EXPECT_EQ(report_["fits"][0]["parameters"][1]["value"].get<double>(), kBeta1);
  EXPECT_EQ(report_["fits"][0]["parameters"][2]["sigma"].get<double>(), 0.06);
  const json& sim = report_["sim"]["runs"][0];
  EXPECT_EQ(sim["Q_grains_per_s"].get<double>(), 250.5);
  EXPECT_EQ(sim["W_B_mm"].get<double>(), 10);
  EXPECT_EQ(sim["fields"]["transition_height"]["H_Tr_mm"].get<double>(), 12.5);
  EXPECT_EQ(report_["sweep"]["varied_columns"], json({"contact.plate_friction"}));
  EXPECT_EQ(report_["sweep"]["configurations"].size(), 6u);
  EXPECT_EQ(report_["calibration"]["parameters"][0]["value"].get<double>(), 0.45);
  EXPECT_EQ(report_["speed_vs_error"]["rows"][1][2], "936.0 ± 3.5");
  // The campaign's fingerprint is the file's SHA-256.
  bool found = false;
  for (const json& in : report_["inputs"])
    if (in["path"].get<std::string>().find("lab/campaign.csv") != std::string::npos) {
      found = true;
      EXPECT_EQ(in["sha256"], Sha256FileHex((root_->path() / "lab/campaign.csv").string()));
    }
  EXPECT_TRUE(found);
  for (const char* k : {"hostname", "cpu_model", "cores"}) EXPECT_TRUE(report_["machine"].contains(k)) << k;
  // The page shows the values with their errors.
  const std::string html = Read(Out() / "report.html");
  EXPECT_NE(html.find("540.5 ± 2.5"), std::string::npos);
  EXPECT_NE(html.find("0.450 ± 0.020"), std::string::npos);
}

TEST_F(Report, WidthLawFittedToExactSweepDataReturnsItsParameters) {
  ASSERT_EQ(status_, 0) << err_;
  ASSERT_TRUE(report_["derived_fits"].contains("sweep_width")) << report_["derived_fits"].dump();
  const json& p = report_["derived_fits"]["sweep_width"]["parameters"];
  EXPECT_NEAR(p[0]["value"].get<double>(), kSweepQ0, 1e-6 * kSweepQ0);
  EXPECT_NEAR(p[1]["value"].get<double>(), kSweepB1, 1e-6);
  EXPECT_NEAR(p[2]["value"].get<double>(), kSweepB2, 1e-5);
}

TEST_F(Report, MissingPartsAreNamed) {
  ASSERT_EQ(status_, 0) << err_;
  EXPECT_EQ(report_["parts"]["video"]["status"], "missing");
  EXPECT_EQ(report_["parts"]["lab"]["status"], "found");
  const std::string html = Read(Out() / "report.html");
  EXPECT_NE(html.find("Missing: tracked videos"), std::string::npos);
  // No D sweep: the Q(D) figure is listed as missing with its reason, in the page too.
  for (const json& f : report_["figures"])
    if (f["id"] == "q_vs_d") {
      EXPECT_EQ(f["status"], "missing");
      EXPECT_NE(html.find("Missing: figure 3"), std::string::npos);
    }
}

TEST_F(Report, FigureDataFilesHoldThePlottedPoints) {
  ASSERT_EQ(status_, 0) << err_;
  const auto q = ReadDat(Out() / "report_files/q_vs_wb.dat");
  const DatBlock* lab = Find(q, "lab campaign");
  ASSERT_NE(lab, nullptr);
  ASSERT_EQ(lab->rows.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(lab->rows[i][0], kWb[i]);
    EXPECT_EQ(lab->rows[i][1], kQ[i]);
    EXPECT_EQ(lab->rows[i][2], kQ[i] - 7);
    EXPECT_EQ(lab->rows[i][3], kQ[i] + 7);
  }
  const DatBlock* res = Find(q, "lab residuals");
  ASSERT_NE(res, nullptr);
  for (int i = 0; i < 4; ++i) {
    const double model = kQ0 * (1 + kBeta1 * std::exp(-kWb[i] / (kBeta2 * kD)));
    EXPECT_NEAR(res->rows[i][1], kQ[i] - model, 1e-6) << i;
  }
  const DatBlock* cal = Find(q, "simulation at the calibrated");
  ASSERT_NE(cal, nullptr);
  ASSERT_EQ(cal->rows.size(), 2u);
  EXPECT_EQ(cal->rows[0][1], 372.5);
  EXPECT_EQ(cal->rows[1][0], 8);
  // The load-cell trace is the log itself (1001 samples, none thinned).
  const auto t = ReadDat(Out() / "report_files/loadcell_traces.dat");
  ASSERT_EQ(t.size(), 1u);
  ASSERT_EQ(t[0].rows.size(), 1001u);
  EXPECT_NEAR(t[0].rows[500][0], 10.0, 1e-12);
  EXPECT_NEAR(t[0].rows[500][1], 200 + 15.5 * 8 + 0.1 * std::sin(3500.0), 1e-3);
  const auto c = ReadDat(Out() / "report_files/calibration.dat");
  const DatBlock* design = Find(c, "DEM design points");
  ASSERT_NE(design, nullptr);
  ASSERT_EQ(design->rows.size(), 3u);
  EXPECT_EQ(design->rows[1], (std::vector<double>{0.5, 0.35, 0, 4}));
  const DatBlock* samples = Find(c, "posterior samples");
  ASSERT_NE(samples, nullptr);
  EXPECT_EQ(samples->rows, (std::vector<std::vector<double>>{{0.44, 0.31}, {0.46, 0.29}, {0.45, 0.32}}));
  const DatBlock* history = Find(c, "convergence history");
  ASSERT_NE(history, nullptr);
  EXPECT_EQ(history->rows[1], (std::vector<double>{1, 0.45, 0.02, 0.3, 0.03, -3.5}));
  const DatBlock* ellipse = Find(c, "95 % ellipse");
  ASSERT_NE(ellipse, nullptr);
  EXPECT_NEAR(ellipse->rows[0][0], 0.45 + std::sqrt(5.991) * 0.02, 1e-9);  // t = 0: (m0 + k s0, m1 + k s1 rho)
  EXPECT_NEAR(ellipse->rows[0][1], 0.3 + std::sqrt(5.991) * 0.03 * -0.4, 1e-9);
  // Every made figure has its SVG beside the page.
  for (const json& f : report_["figures"])
    if (f["status"] == "made") {
      EXPECT_GT(fs::file_size(Out() / f["svg"].get<std::string>()), 1000u) << f["id"];
    }
}

const json* FigureEntry(const json& report, const std::string& id) {
  for (const json& f : report["figures"])
    if (f["id"] == id) return &f;
  return nullptr;
}

TEST_F(Report, MisfitSurfaceDataAndContoursAreThoseOfTheKnownQuadratic) {
  ASSERT_EQ(status_, 0) << err_;
  const json* f = FigureEntry(report_, "calibration_misfit");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ((*f)["status"], "made") << f->dump();
  const auto c = ReadDat(Out() / "report_files/calibration_misfit.dat");
  const DatBlock* grid = Find(c, "misfit surface");
  ASSERT_NE(grid, nullptr);
  ASSERT_EQ(grid->rows.size(), 29u * 21u);
  for (int j = 0; j < 21; ++j)
    for (int i = 0; i < 29; ++i) {
      const auto& row = grid->rows[j * 29 + i];
      EXPECT_NEAR(row[0], GridA(i), 1e-12);
      EXPECT_NEAR(row[1], GridB(j), 1e-12);
      EXPECT_NEAR(row[2], Chi2(GridA(i), GridB(j)), 1e-8 * row[2]);  // 10 significant digits
      EXPECT_NEAR(row[3], Chi2(GridA(i), GridB(j)) - kChi2Min, 1e-8 * row[2]);
    }
  const DatBlock* design = Find(c, "DEM design points");
  ASSERT_NE(design, nullptr);
  ASSERT_EQ(design->rows.size(), 3u);
  EXPECT_EQ(design->rows[0][3], 4.0);
  EXPECT_TRUE(std::isnan(design->rows[1][3]));
  EXPECT_EQ(design->rows[2][3], 2.5);
  const DatBlock* star = Find(c, "theta*");
  ASSERT_NE(star, nullptr);
  EXPECT_EQ(star->rows[0], (std::vector<double>{0.45, 0.3, 0.02, 0.03}));
  // The contour lines gnuplot drew lie on the analytic ellipses Delta chi2 = 2.30 and 6.18
  // (linear interpolation between grid nodes: within 3 %).
  std::map<int, int> on_level;
  std::ifstream in(Out() / "report_files/calibration_misfit_contours.dat");
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    double a, b, z;
    ss >> a >> b >> z;
    const double dchi2 = Chi2(a, b) - kChi2Min;
    ASSERT_TRUE(std::abs(z - 2.30) < 1e-9 || std::abs(z - 6.18) < 1e-9) << line;
    EXPECT_NEAR(dchi2, z, 0.03 * z) << line;
    ++on_level[z < 4 ? 0 : 1];
  }
  EXPECT_GT(on_level[0], 20);
  EXPECT_GT(on_level[1], 20);
}

TEST_F(Report, VideoOutletProfileIsDrawnOnTheSimulationsAxes) {
  ASSERT_EQ(status2_, 0) << err2_;
  EXPECT_EQ(report2_["parts"]["video"]["status"], "found");
  const auto d = ReadDat(Out().parent_path() / "out2/report_files/outlet_profiles.dat");
  const DatBlock* v = Find(d, "video kinematic_tracks.h5");
  ASSERT_NE(v, nullptr);
  // The plotted points are the arrays of /outlet_profile of tracks.h5 (J in grains/(mm s)).
  H5File h5 = H5File::OpenRead((root_->path() / "video/kinematic_tracks.h5").string());
  const auto x = H5ReadDoubles(h5.id(), "/outlet_profile/x_m"), vy = H5ReadDoubles(h5.id(), "/outlet_profile/vy_m_s");
  const auto phi = H5ReadDoubles(h5.id(), "/outlet_profile/packing_fraction"), j = H5ReadDoubles(h5.id(), "/outlet_profile/number_flux_per_m_s");
  const auto vn = H5ReadDoubles(h5.id(), "/outlet_profile/v_over_v_c"), jn = H5ReadDoubles(h5.id(), "/outlet_profile/flux_over_flux_c");
  ASSERT_EQ(v->rows.size(), x.size());
  ASSERT_GE(x.size(), 5u);
  for (std::size_t i = 0; i < x.size(); ++i) {
    EXPECT_NEAR(v->rows[i][0], x[i] * 1e3, 1e-9 * x[i] * 1e3);
    EXPECT_NEAR(v->rows[i][1], vy[i], 1e-9 * std::abs(vy[i]));  // 10 significant digits
    EXPECT_NEAR(v->rows[i][3], phi[i], 1e-9 * std::abs(phi[i]));
    EXPECT_NEAR(v->rows[i][5], j[i] * 1e-3, 1e-9 * std::abs(j[i] * 1e-3));
    EXPECT_NEAR(v->rows[i][8], vn[i], 1e-9 * std::abs(vn[i]));
    EXPECT_NEAR(v->rows[i][10], jn[i], 1e-9 * std::abs(jn[i]) + 1e-12);  // the report's J/J_c is the video's own (one definition)
  }
  // The simulation's number flux on the same axes: j / m̄ in grains/(mm s), and J/J_c.
  const DatBlock* s = Find(d, "simulation run1");
  ASSERT_NE(s, nullptr);
  ASSERT_EQ(s->rows.size(), 21u);
  for (int i = 0; i <= 20; ++i) {
    const double xr = -1 + 0.1 * i, sq = std::sqrt(std::max(0.0, 1 - xr * xr));
    const double flux = -0.2 * sq * 0.8 * std::pow(sq * sq, 0.4) * 10;
    EXPECT_NEAR(s->rows[i][5], flux / kGrainMassKg * 1e-3, 1e-9 * std::abs(flux / kGrainMassKg * 1e-3) + 1e-12) << i;
    EXPECT_NEAR(s->rows[i][10], flux / (-0.2 * 0.8 * 10), 1e-9) << i;
  }
  // The calibration without a misfit surface names it as missing.
  const json* f = FigureEntry(report2_, "calibration_misfit");
  ASSERT_NE(f, nullptr);
  EXPECT_EQ((*f)["status"], "missing");
  EXPECT_NE((*f)["reason"].get<std::string>().find("misfit_surface"), std::string::npos);
  const std::string html = Read(Out().parent_path() / "out2/report.html");
  EXPECT_NE(html.find("misfit_surface"), std::string::npos);
}

TEST_F(Report, ExistingOutputNeedsForceAndMissingFolderIsAnError) {
  ASSERT_EQ(status_, 0) << err_;
  const fs::path r = root_->path();
  test::CommandResult c = test::RunHopper(fmt::format("-q report --lab {0}/lab --out {0}/out/report.html", r.string()));
  EXPECT_EQ(c.status, 2);
  EXPECT_NE(c.err.find("--force"), std::string::npos) << c.err;
  c = test::RunHopper(fmt::format("-q report --lab {0}/no_such --out {0}/other/report.html", r.string()));
  EXPECT_EQ(c.status, 2);
  EXPECT_NE(c.err.find("no_such"), std::string::npos) << c.err;
  EXPECT_FALSE(fs::exists(r / "other/report.html"));
}

// ---- the page in a real browser --------------------------------------------------------------

struct Browser {
  int status = -1;
  std::string out, err;
};
Browser RunChromium(const std::string& args, const fs::path& profile) {
  const test::CommandResult c = test::RunCommand(
      "timeout 120 /usr/bin/chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
      "--disable-background-networking --disable-component-update --disable-sync --hide-scrollbars --enable-logging=stderr --v=0 "
      "--user-data-dir=" + fs::absolute(profile).string() + " " + args);
  return {c.status, c.out, c.err};
}

TEST_F(Report, RendersInHeadlessChromium) {
  ASSERT_EQ(status_, 0) << err_;
  if (!fs::exists("/usr/bin/chromium")) GTEST_SKIP() << "no /usr/bin/chromium (Debian package chromium): browser check skipped";
  const fs::path page = fs::absolute(Out() / "report.html");
  const fs::path artefacts = fs::path(test::BinaryDir()) / "test_artefacts/report";
  fs::create_directories(artefacts);
  const Browser dom = RunChromium("--dump-dom file://" + page.string(), root_->path() / "profile1");
  if (dom.status != 0 || dom.out.find("<html") == std::string::npos)
    GTEST_SKIP() << "Chromium cannot run here (status " << dom.status << "): " << dom.err.substr(0, 600);
  for (const auto& [name, width] : {std::pair{"desktop", 1280}, std::pair{"narrow", 420}}) {
    const fs::path png = artefacts / fmt::format("report_{}.png", name);
    fs::remove(png);
    const Browser shot = RunChromium(fmt::format("--screenshot={} --window-size={},4000 file://{}", png.string(), width, page.string()),
                                     root_->path() / fmt::format("profile_{}", name));
    EXPECT_TRUE(fs::exists(png) && fs::file_size(png) > 10000) << name << ": " << shot.err.substr(0, 600);
    for (const char* bad : {"Uncaught", "ERROR:CONSOLE", "Failed to load resource", "Not allowed to load"})
      EXPECT_EQ(shot.err.find(bad), std::string::npos) << name << ": " << bad << "\n" << shot.err;
  }
  for (const char* bad : {"Uncaught", "ERROR:CONSOLE", "Failed to load resource", "Not allowed to load"})
    EXPECT_EQ(dom.err.find(bad), std::string::npos) << bad << "\n" << dom.err;
  const std::string& d = dom.out;
  // Every figure made is in the DOM as an inline <svg> with plotted paths.
  int made = 0;
  for (const json& f : report_["figures"]) {
    if (f["status"] != "made") continue;
    ++made;
    const std::string open = fmt::format("<figure id=\"fig-{}\">", f["id"].get<std::string>());
    const std::size_t a = d.find(open);
    ASSERT_NE(a, std::string::npos) << f["id"];
    const std::size_t b = d.find("</figure>", a);
    const std::string fig = d.substr(a, b - a);
    EXPECT_NE(fig.find("<svg"), std::string::npos) << f["id"];
    int paths = 0;
    for (std::size_t p = fig.find("<path"); p != std::string::npos; p = fig.find("<path", p + 1)) ++paths;
    EXPECT_GT(paths, 20) << f["id"];
  }
  EXPECT_GE(made, 6);
  // No src at all; every href an anchor of the page; no external URL anywhere in the file.
  EXPECT_EQ(d.find(" src="), std::string::npos);
  std::set<std::string> ids;
  const std::regex id_re(R"(\bid="([^"]+)\")");
  for (auto it = std::sregex_iterator(d.begin(), d.end(), id_re); it != std::sregex_iterator(); ++it) ids.insert((*it)[1]);
  const std::regex href_re(R"(\bhref="([^"]*)\")");
  int hrefs = 0;
  for (auto it = std::sregex_iterator(d.begin(), d.end(), href_re); it != std::sregex_iterator(); ++it) {
    const std::string h = (*it)[1];
    ++hrefs;
    ASSERT_FALSE(h.empty());
    EXPECT_EQ(h[0], '#') << h;
    EXPECT_TRUE(ids.count(h.substr(1))) << "broken reference " << h;
  }
  EXPECT_GT(hrefs, 10);
  const std::string html = Read(page);
  EXPECT_EQ(html.find("http://"), std::string::npos);
  EXPECT_EQ(html.find("https://"), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
}

}  // namespace
}  // namespace hopper
