// Campaigns: manifest reading (TOML and CSV) with located errors, per-configuration statistics
// against hand computation (Student t interval, outliers), and the shipped sample
// data_samples/loadcell/: every file against its true Q (truth.csv), and the width-law
// parameters Q0, beta1, beta2 recovered from the campaign table by an independent fit.
#include "exp/loadcell/campaign.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "core/error.hpp"
#include "core/units.hpp"
#include "test_util.hpp"

namespace hopper::loadcell {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

std::string ManifestError(const std::string& path) {
  try {
    ReadManifest(path, ReadOptions{});
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Manifest, TomlDefaultsGeometryAndGrainMass) {
  test::ScratchDir dir("loadcell_manifest_toml");
  Write(dir / "m.toml",
        "[defaults]\noutlet_mm = 18.0\ngrain_diameter_mm = 2.0\n"
        "[read]\ndelimiter = \"comma\"\n"
        "[[run]]\nfile = \"a.csv\"\nbaffle_mm = 5.0\nrepeat = 1\n"
        "[[run]]\nfile = \"sub/b.csv\"\nwidth_mm = 30.0\nrepeat = 2\nwindow_s = [2.0, 12.5]\n");
  const Manifest m = ReadManifest(dir / "m.toml", ReadOptions{});
  ASSERT_EQ(m.runs.size(), 2u);
  EXPECT_EQ(m.read.delimiter, ',');
  EXPECT_NEAR(m.runs[0].width_m, 28e-3, 1e-12);  // W = D + 2 W_B
  EXPECT_NEAR(m.runs[1].baffle_m, 6e-3, 1e-12);
  // m = rho pi d^3 / 6 = 7800 * pi * (2e-3)^3 / 6 = 3.2673e-5 kg.
  EXPECT_NEAR(m.runs[0].grain_mass_kg, 3.26726e-5, 1e-9);
  EXPECT_EQ(m.runs[1].file, (dir.path() / "sub/b.csv").lexically_normal().string());
  ASSERT_TRUE(m.runs[1].window_s.has_value());
  EXPECT_DOUBLE_EQ(m.runs[1].window_s->second, 12.5);
  EXPECT_EQ(m.runs[1].name, "b");
}

TEST(Manifest, TomlErrorsNameTheLine) {
  test::ScratchDir dir("loadcell_manifest_errors");
  Write(dir / "typo.toml", "[defaults]\noutlet_mm = 18\n[[run]]\nfile = \"a.csv\"\nbafle_mm = 5\n");
  EXPECT_THAT(ManifestError(dir / "typo.toml"), AllOf(HasSubstr("typo.toml:"), HasSubstr("baffle_mm (W_B) or width_mm")));
  Write(dir / "unknown.toml", "[defaults]\noutlet_mm = 18\n[[run]]\nfile = \"a.csv\"\nbaffle_mm = 5\ncolour = 1\n");
  EXPECT_THAT(ManifestError(dir / "unknown.toml"), AllOf(HasSubstr("unknown.toml:6"), HasSubstr("unknown key"), HasSubstr("colour")));
  Write(dir / "inconsistent.toml", "[[run]]\nfile = \"a.csv\"\noutlet_mm = 18\nbaffle_mm = 5\nwidth_mm = 30\n");
  EXPECT_THAT(ManifestError(dir / "inconsistent.toml"), AllOf(HasSubstr("inconsistent.toml:2"), HasSubstr("W = D + 2 W_B")));
  Write(dir / "neg.toml", "[[run]]\nfile = \"a.csv\"\noutlet_mm = -3\nbaffle_mm = 5\n");
  EXPECT_THAT(ManifestError(dir / "neg.toml"), AllOf(HasSubstr("neg.toml:3"), HasSubstr("outlet_mm > 0")));
  Write(dir / "dup.toml", "[defaults]\noutlet_mm = 18\n[[run]]\nfile = \"a.csv\"\nbaffle_mm = 5\n[[run]]\nfile = \"x/a.csv\"\nbaffle_mm = 6\n");
  EXPECT_THAT(ManifestError(dir / "dup.toml"), AllOf(HasSubstr("would both write files/a.json"), HasSubstr("x/a.csv"), HasSubstr("dup.toml:")));
  Write(dir / "empty.toml", "[defaults]\noutlet_mm = 18\n");
  EXPECT_THAT(ManifestError(dir / "empty.toml"), HasSubstr("no [[run]] entries"));
  EXPECT_THAT(ManifestError(dir / "m.yaml"), HasSubstr("a manifest is a .toml or .csv file"));
}

TEST(Manifest, CsvWithEmptyCells) {
  test::ScratchDir dir("loadcell_manifest_csv");
  Write(dir / "m.csv",
        "# campaign 3\nfile,outlet_mm,baffle_mm,width_mm,repeat,grain_mass_g\n"
        "a.csv,18,5,,1,\nb.csv,18,,40,2,0.033\n");
  const Manifest m = ReadManifest(dir / "m.csv", ReadOptions{});
  ASSERT_EQ(m.runs.size(), 2u);
  EXPECT_NEAR(m.runs[0].width_m, 28e-3, 1e-12);
  EXPECT_NEAR(m.runs[1].baffle_m, 11e-3, 1e-12);
  EXPECT_NEAR(m.runs[1].grain_mass_kg, 3.3e-5, 1e-15);
  Write(dir / "bad.csv", "file,outlet_mm,baffle_mm,repeat\na.csv,18,five,1\n");
  EXPECT_THAT(ManifestError(dir / "bad.csv"), AllOf(HasSubstr("bad.csv:2"), HasSubstr("\"baffle_mm\": \"five\" is not a number")));
  Write(dir / "col.csv", "file,outlet_mm,baffle,repeat\na.csv,18,5,1\n");
  EXPECT_THAT(ManifestError(dir / "col.csv"), AllOf(HasSubstr("col.csv:1"), HasSubstr("unknown column \"baffle\"")));
}

// The two manifest forms share one reader of the geometry and grain keys: the same entries give
// the same configurations, and the same bad value gives the same message apart from the location.
TEST(Manifest, TomlAndCsvGiveTheSameConfigurationsAndMessages) {
  test::ScratchDir dir("loadcell_manifest_forms");
  Write(dir / "m.toml",
        "[[run]]\nfile = \"a.csv\"\noutlet_mm = 18\nbaffle_mm = 5\nrepeat = 1\n"
        "[[run]]\nfile = \"b.csv\"\noutlet_mm = 12\nwidth_mm = 40\nrepeat = 2\ngrain_diameter_mm = 3\ngrain_density_kg_m3 = 2500\n"
        "window_s = [1.5, 9]\n"
        "[[run]]\nfile = \"c.csv\"\noutlet_mm = 18\nbaffle_mm = 5\nwidth_mm = 28\ngrain_mass_g = 0.04\n");
  Write(dir / "m.csv",
        "file,outlet_mm,baffle_mm,width_mm,repeat,grain_diameter_mm,grain_density_kg_m3,grain_mass_g,window_start_s,window_end_s\n"
        "a.csv,18,5,,1,,,,,\nb.csv,12,,40,2,3,2500,,1.5,9\nc.csv,18,5,28,,,,0.04,,\n");
  const Manifest t = ReadManifest(dir / "m.toml", ReadOptions{}), c = ReadManifest(dir / "m.csv", ReadOptions{});
  ASSERT_EQ(t.runs.size(), 3u);
  ASSERT_EQ(c.runs.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    const RunConfiguration &a = t.runs[i], &b = c.runs[i];
    EXPECT_EQ(a.file, b.file);
    EXPECT_EQ(a.name, b.name);
    EXPECT_DOUBLE_EQ(a.outlet_m, b.outlet_m);
    EXPECT_DOUBLE_EQ(a.baffle_m, b.baffle_m);
    EXPECT_DOUBLE_EQ(a.width_m, b.width_m);
    EXPECT_DOUBLE_EQ(a.grain_diameter_m, b.grain_diameter_m);
    EXPECT_DOUBLE_EQ(a.grain_mass_kg, b.grain_mass_kg);
    EXPECT_EQ(a.repeat, b.repeat);
    EXPECT_EQ(a.window_s, b.window_s);
  }
  // b: m = rho pi d^3 / 6 = 2500 * pi * (3e-3)^3 / 6 = 3.534e-5 kg; W_B = (40 - 12) / 2 = 14 mm.
  EXPECT_NEAR(c.runs[1].grain_mass_kg, 2500 * M_PI * 27e-9 / 6, 1e-15);
  EXPECT_NEAR(c.runs[1].baffle_m, 14e-3, 1e-12);

  // Bad values of the shared keys, as a TOML run (outlet_mm = 18 first) and as a CSV row.
  struct Bad {
    std::string toml, csv_header, csv_row;
  };
  const std::vector<Bad> cases = {
      {"baffle_mm = 5\ngrain_diameter_mm = -2\n", "baffle_mm,grain_diameter_mm", "5,-2"},
      {"baffle_mm = 5\ngrain_mass_g = 0\n", "baffle_mm,grain_mass_g", "5,0"},
      {"baffle_mm = 5\ngrain_density_kg_m3 = -7800\n", "baffle_mm,grain_density_kg_m3", "5,-7800"},
      {"baffle_mm = -1\n", "baffle_mm", "-1"},
      {"width_mm = 10\n", "width_mm", "10"},
      {"baffle_mm = 5\nwidth_mm = 30\n", "baffle_mm,width_mm", "5,30"},
      {"repeat = 1\n", "repeat", "1"},  // neither baffle_mm nor width_mm
  };
  auto after_location = [](const std::string& message, const std::string& file) {
    // "<dir>/bad.toml:2: rest" -> "rest"; the file name must be in the location.
    const std::size_t at = message.find(file + ":");
    if (at == std::string::npos) return std::string("no location in: ") + message;
    const std::size_t colon = message.find(": ", at);
    return message.substr(colon + 2);
  };
  for (const Bad& b : cases) {
    Write(dir / "bad.toml", "[[run]]\nfile = \"a.csv\"\noutlet_mm = 18\n" + b.toml);
    Write(dir / "bad.csv", "file,outlet_mm," + b.csv_header + "\na.csv,18," + b.csv_row + "\n");
    const std::string from_toml = ManifestError(dir / "bad.toml"), from_csv = ManifestError(dir / "bad.csv");
    ASSERT_FALSE(from_toml.empty()) << b.toml;
    EXPECT_EQ(after_location(from_toml, "bad.toml"), after_location(from_csv, "bad.csv")) << b.toml;
    EXPECT_THAT(from_csv, HasSubstr("bad.csv:2: ")) << b.csv_row;
    EXPECT_THAT(from_toml, HasSubstr("bad.toml:2: ")) << b.toml;  // the run's file line
  }
}

RunOutcome Fake(double wb_mm, int repeat, double q_g_s, double se_g_s) {
  RunOutcome r;
  r.config.outlet_m = 18e-3;
  r.config.baffle_m = wb_mm * 1e-3;
  r.config.width_m = 18e-3 + 2 * wb_mm * 1e-3;
  r.config.grain_diameter_m = 2e-3;
  r.config.grain_mass_kg = 3.26726e-5;
  r.config.repeat = repeat;
  r.ok = true;
  r.result.q_kg_s = q_g_s * 1e-3;
  r.result.q_se_kg_s = se_g_s * 1e-3;
  return r;
}

TEST(Campaign, StatisticsAgainstHandComputation) {
  // Five repeats 15.0, 15.2, 15.4, 15.6, 15.8 g/s: mean 15.4, sd = sqrt(0.1) = 0.316228,
  // se = 0.141421, t(0.975, 4) = 2.776445, CI = 15.4 -+ 0.392649.
  std::vector<RunOutcome> runs;
  for (int r = 0; r < 5; ++r) runs.push_back(Fake(5.0, r + 1, 15.0 + 0.2 * r, 0.02));
  // A second configuration with one gross outlier and one skipped file.
  runs.push_back(Fake(10.0, 1, 15.50, 0.02));
  runs.push_back(Fake(10.0, 2, 15.52, 0.02));
  runs.push_back(Fake(10.0, 3, 15.48, 0.02));
  runs.push_back(Fake(10.0, 4, 15.51, 0.02));
  runs.push_back(Fake(10.0, 5, 17.50, 0.02));
  RunOutcome bad = Fake(10.0, 6, 0.0, 0.0);
  bad.ok = false;
  bad.error = "x.csv:3: ...";
  runs.push_back(bad);
  const std::vector<ConfigurationSummary> t = SummariseCampaign(runs, CampaignOptions{});
  ASSERT_EQ(t.size(), 2u);
  const double m = 3.26726e-5;
  EXPECT_EQ(t[0].n_repeats, 5);
  EXPECT_EQ(t[0].n_used, 5);
  EXPECT_NEAR(t[0].q_kg_s, 15.4e-3, 1e-12);
  EXPECT_NEAR(t[0].q_sd_grains_s * m, 0.316228e-3, 1e-9);
  EXPECT_NEAR(t[0].q_se_kg_s, 0.141421e-3, 1e-9);
  EXPECT_NEAR(t[0].q_ci95_low_grains_s * m, 15.4e-3 - 0.392649e-3, 1e-8);
  EXPECT_NEAR(t[0].q_ci95_high_grains_s * m, 15.4e-3 + 0.392649e-3, 1e-8);
  EXPECT_TRUE(t[0].flags.empty());
  EXPECT_EQ(t[1].n_repeats, 6);
  EXPECT_EQ(t[1].n_used, 4);
  EXPECT_THAT(t[1].outlier_repeats, ::testing::ElementsAre(5));
  EXPECT_THAT(t[1].flags, ::testing::Contains("outlier_repeat_5"));
  EXPECT_THAT(t[1].flags, ::testing::Contains("skipped_repeat_6"));
  EXPECT_NEAR(t[1].q_kg_s, 15.5025e-3, 1e-12);
  CampaignOptions keep;
  keep.keep_outliers = true;
  EXPECT_EQ(SummariseCampaign(runs, keep)[1].n_used, 5);
}

// Rows of a CSV with '#' comments, as maps from column to cell.
std::vector<std::map<std::string, std::string>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::vector<std::string> header;
  std::vector<std::map<std::string, std::string>> rows;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    if (header.empty()) {
      header = cells;
      continue;
    }
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < header.size() && i < cells.size(); ++i) row[header[i]] = cells[i];
    rows.push_back(row);
  }
  return rows;
}

TEST(ShippedSample, RecoversTrueRatesAndTheWidthLaw) {
  const std::string dir = test::SourceDir() + "/data_samples/loadcell";
  const Manifest manifest = ReadManifest(dir + "/manifest.toml", ReadOptions{});
  ASSERT_EQ(manifest.runs.size(), 45u);
  const std::vector<RunOutcome> runs = ProcessRuns(manifest, FlowRateOptions{}, nullptr);
  std::map<std::string, double> truth;
  for (const auto& row : ReadCsv(dir + "/truth.csv"))
    truth[std::filesystem::path(row.at("file")).stem().string()] = std::stod(row.at("Q_true_grains_per_s"));
  int covered = 0;
  for (const RunOutcome& r : runs) {
    ASSERT_TRUE(r.ok) << r.error;
    const double q = r.result.q_kg_s / r.config.grain_mass_kg;
    const double t = truth.at(r.config.name);
    EXPECT_NEAR(q, t, 0.01 * t) << r.config.name;
    if (r.result.q_ci95_low_kg_s <= t * r.config.grain_mass_kg && t * r.config.grain_mass_kg <= r.result.q_ci95_high_kg_s)
      ++covered;
  }
  EXPECT_GE(covered, 38) << "95 % intervals cover the truth in " << covered << " of 45 files";  // P(< 38) ~ 1e-3

  // Width law Q = Q0 (1 + beta1 exp(-W_B / (beta2 d))) from the table, weighted by 1/se^2:
  // linear in (Q0, Q0 beta1) for fixed beta2, which is scanned on a fine grid.
  const std::vector<ConfigurationSummary> table = SummariseCampaign(runs, CampaignOptions{});
  ASSERT_EQ(table.size(), 9u);
  double best_chi2 = 1e300, best_q0 = 0, best_b1 = 0, best_b2 = 0;
  for (double b2 = 0.3; b2 <= 4.0; b2 += 0.001) {
    double sww = 0, swx = 0, swxx = 0, swy = 0, swxy = 0;
    for (const ConfigurationSummary& s : table) {
      const double w = 1.0 / (s.q_se_grains_s * s.q_se_grains_s);
      const double x = std::exp(-s.baffle_m / (b2 * s.grain_diameter_m));
      sww += w, swx += w * x, swxx += w * x * x, swy += w * s.q_grains_s, swxy += w * x * s.q_grains_s;
    }
    const double det = sww * swxx - swx * swx;
    const double a = (swy * swxx - swx * swxy) / det;  // Q0
    const double b = (sww * swxy - swx * swy) / det;   // Q0 beta1
    double chi2 = 0;
    for (const ConfigurationSummary& s : table) {
      const double model = a + b * std::exp(-s.baffle_m / (b2 * s.grain_diameter_m));
      chi2 += std::pow((s.q_grains_s - model) / s.q_se_grains_s, 2);
    }
    if (chi2 < best_chi2) best_chi2 = chi2, best_q0 = a, best_b1 = b / a, best_b2 = b2;
  }
  std::fprintf(stderr, "recovered Q0 = %.2f grains/s, beta1 = %.4f, beta2 = %.3f (chi2 = %.2f, 6 dof)\n", best_q0, best_b1,
               best_b2, best_chi2);
  // Tolerances: the repeat scatter of the generator is 0.8 %, so configuration means carry ~0.4 %.
  EXPECT_NEAR(best_q0, 477.0, 0.015 * 477.0);
  EXPECT_NEAR(best_b1, 0.29, 0.04);
  EXPECT_NEAR(best_b2, 1.3, 0.3);
}

}  // namespace
}  // namespace hopper::loadcell
