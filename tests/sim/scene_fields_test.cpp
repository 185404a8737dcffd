// Coarse-grained fields of a hopper run (`hopper sim` with a [fields] table), against
// independent measurements of the same run:
//   - the packing fraction integrated over a region inside the pile, divided by the area of one
//     bead, equals the mean number of grain centres in that region counted from the H5MD
//     trajectory frames taken at the same steps (the kernel moves area across the region's
//     border, which cancels for a uniform packing: tolerance kRegionTolerance below);
//   - the flow rate from the outlet profile, −∫ j(x) dx / m, agrees with Q counted from the
//     outlet crossings (a different method on the same run) within 3 combined standard errors;
//   - the fields are in the cg layout (cg::ReadFields reads them back; the video analysis writes
//     the same), the outlet profile and H_Tr groups exist with units;
//   - without [fields] the outputs hold nothing of it (same files, no field groups or keys).
#include <gtest/gtest.h>
#include <hdf5.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "cg/coarse_graining.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/units.hpp"
#include "sim/scene/fields.hpp"
#include "sim/scene/scene.hpp"
#include "test_util.hpp"

namespace hopper::sim {
namespace {

// Where the region count may differ from the integrated packing fraction: the snapshots are
// correlated (80 of them, the region holds ~80 grains, so the statistical error of the mean
// count is ~1 %), and the kernel (c = 2 d) smooths the layering of the packing at the region's
// border, a second-order effect of a few per cent of one row of grains (~15 of ~100 grains per
// row along the border, weighted by the density gradient). 4 % fails on any factor error
// (area, cell size, kernel normalisation), which are 10 % or more.
constexpr double kRegionTolerance = 0.04;

std::string QuickScene(bool fields) {
  std::ifstream in(test::SourceDir() + "/data_samples/scenes/quick.toml");
  std::stringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  const std::string key = "trajectory_interval_s = 0.05";
  const auto at = s.find(key);
  EXPECT_NE(at, std::string::npos) << "quick.toml changed: no '" << key << "'";
  if (at != std::string::npos) s.replace(at, key.size(), "trajectory_interval_s = 0.01");
  if (fields) s += "\n[fields]\ninterval_s = 0.01\ncell_mm = 2.0\nwidth_mm = 4.0\n";
  return s;
}

std::vector<double> Read(hid_t f, const std::string& path, std::vector<hsize_t>* dims) { return H5ReadDoubles(f, path, dims); }

std::set<std::string> RootObjects(const std::string& path) {
  std::set<std::string> names;
  const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  EXPECT_GE(f, 0) << path;
  H5Literate(
      f, H5_INDEX_NAME, H5_ITER_NATIVE, nullptr,
      [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
        static_cast<std::set<std::string>*>(data)->insert(name);
        return 0;
      },
      &names);
  H5Fclose(f);
  return names;
}

TEST(SceneFields, FieldsIntegrateToTheGrainCountAndProfileFluxMatchesCountedQ) {
  test::ScratchDir dir("scene_fields_on");
  {
    std::ofstream f(dir / "q.toml");
    f << QuickScene(true);
  }
  const test::CommandResult run = test::RunHopper("--quiet sim " + (dir / "q.toml") + " --out " + (dir / "run") + " --threads 1");
  ASSERT_EQ(run.status, 0) << run.err;
  nlohmann::json j;
  std::ifstream(dir / "run/results.json") >> j;
  ASSERT_EQ(j["status"], "steady") << j["message"];
  ASSERT_TRUE(j.contains("fields"));
  const nlohmann::json& fj = j["fields"];
  EXPECT_EQ(fj["snapshots"], 80);  // 0.21 .. 1.0 s every 10 ms
  const Scene scene = LoadScene(dir / "q.toml");

  // (1) Packing fraction over a region inside the pile vs grain centres counted in the frames.
  const hid_t f = H5Fopen((dir / "run/results.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  const cg::Fields fields = cg::ReadFields(f, "/fields");
  EXPECT_EQ(fields.snapshots, 80);
  const cg::Grid& g = fields.grid;
  EXPECT_NEAR(g.dx_m, 0.002, 1e-15);
  EXPECT_EQ(g.nx, 15);  // 30 mm / 2 mm
  const double x_lo = 0.004, x_hi = 0.026, y_lo = 0.030, y_hi = 0.044;  // cell edges, c = 4 mm from the walls
  double phi_area = 0;
  for (int iy = 0; iy < g.ny; ++iy)
    for (int ix = 0; ix < g.nx; ++ix)
      if (g.XCentre_m(ix) > x_lo && g.XCentre_m(ix) < x_hi && g.YCentre_m(iy) > y_lo && g.YCentre_m(iy) < y_hi)
        phi_area += fields.packing_fraction[fields.Index(ix, iy)] * g.dx_m * g.dy_m;
  const double bead_area = kPi * 0.001 * 0.001;
  const double from_fields = phi_area / bead_area;

  const hid_t t = H5Fopen((dir / "run/trajectory.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(t, 0);
  std::vector<hsize_t> dims;
  const std::vector<double> pos = Read(t, "/particles/all/position/value", &dims);
  ASSERT_EQ(dims.size(), 3u);
  const std::vector<double> time = Read(t, "/particles/all/position/time", &dims);
  H5Fclose(t);
  const std::size_t n = 274;
  double counted = 0;
  int frames = 0;
  for (std::size_t k = 0; k < time.size(); ++k) {
    if (time[k] < fj["first_s"].get<double>() - 1e-9) continue;
    ++frames;
    for (std::size_t i = 0; i < n; ++i) {
      const double x = pos[(k * n + i) * 2], y = pos[(k * n + i) * 2 + 1];
      counted += (x >= x_lo && x < x_hi && y >= y_lo && y < y_hi) ? 1.0 : 0.0;
    }
  }
  ASSERT_EQ(frames, 80);  // the same steps as the snapshots
  counted /= frames;
  EXPECT_GT(counted, 50.0);  // the region is inside the pile
  EXPECT_NEAR(from_fields, counted, kRegionTolerance * counted) << "integrated phi / bead area vs counted grains";
  std::fprintf(stderr, "[ info ] region: %.2f grains from the packing fraction, %.2f counted\n", from_fields, counted);

  // (2) Flow rate from the outlet profile vs the counted Q.
  const double q = j["Q_grains_per_s"], q_se = j["Q_se_grains_per_s"];
  const double qp = fj["Q_profile_grains_per_s"], qp_se = fj["Q_profile_se_grains_per_s"];
  EXPECT_GT(qp_se, 0.0);
  EXPECT_LT(qp_se, 0.2 * qp);
  EXPECT_NEAR(qp, q, 3.0 * std::hypot(q_se, qp_se)) << "profile flux vs counted crossings";
  std::fprintf(stderr, "[ info ] Q counted %.1f +- %.1f, from the profile %.1f +- %.1f grains/s\n", q, q_se, qp, qp_se);

  // (3) Layout: groups, units, the profile and H_Tr.
  for (const char* group : {"/fields", "/outlet_fields", "/transition_fields", "/outlet_profile", "/transition_height"})
    EXPECT_TRUE(H5Exists(f, group)) << group;
  EXPECT_EQ(H5GetStringAttribute(f, "/outlet_profile/flux_kg_m_s", "unit"), "kg/(m s)");
  EXPECT_EQ(H5GetStringAttribute(f, "/fields/contact_stress_yy_N_m", "unit"), "N/m");
  EXPECT_EQ(H5GetStringAttribute(f, "/results/Q_profile_grains_per_s", "unit"), "1/s");
  const cg::Fields band = cg::ReadFields(f, "/outlet_fields");
  EXPECT_EQ(band.grid.ny, 1);
  EXPECT_EQ(band.geometry, cg::Geometry::kX);
  H5Fclose(f);
  // Contact stress present (contacts were recorded at the snapshots): the pile presses down.
  double syy = 0;
  for (double v : fields.contact_stress_yy_N_m) syy += v;
  EXPECT_GT(syy, 0.0);
  EXPECT_TRUE(fj["transition_height"].is_object());
  // The quick pile (60 mm) is near the lowest that holds a mass-flow region: depending on the run
  // H_Tr is found inside the pile or reported as not measurable, never above the pile.
  const nlohmann::json& tr = fj["transition_height"];
  if (tr["ok"].get<bool>()) {
    EXPECT_GT(tr["H_Tr_mm"].get<double>(), 0.0) << tr.dump();
    EXPECT_LT(tr["H_Tr_mm"].get<double>(), 60.0) << tr.dump();
    EXPECT_GT(tr["H_Tr_se_mm"].get<double>(), 0.0) << tr.dump();
  } else {
    EXPECT_NE(tr["message"].get<std::string>().find("too low"), std::string::npos) << tr.dump();
  }
  EXPECT_TRUE(fj["outlet_profile"].is_object());
  EXPECT_GT(fj["outlet_profile"]["phi_c"].get<double>(), 0.3);
  EXPECT_LT(fj["outlet_profile"]["vy_c_m_s"].get<double>(), 0.0);
  EXPECT_EQ(scene.fields.interval_s, 0.01);
}

TEST(SceneFields, WithoutAFieldsTableNothingExtraIsWritten) {
  test::ScratchDir dir("scene_fields_off");
  for (bool on : {false, true}) {
    std::ofstream f(dir / (on ? "on.toml" : "off.toml"));
    f << QuickScene(on);
  }
  const test::CommandResult off =
      test::RunHopper("--quiet sim " + (dir / "off.toml") + " --out " + (dir / "off") + " --threads 1 --duration-s 0.05");
  ASSERT_EQ(off.status, 0) << off.err;
  const test::CommandResult on =
      test::RunHopper("--quiet sim " + (dir / "on.toml") + " --out " + (dir / "on") + " --threads 1 --duration-s 0.05");
  ASSERT_EQ(on.status, 0) << on.err;
  std::set<std::string> files_off, files_on;
  for (const auto& e : std::filesystem::directory_iterator(dir / "off")) files_off.insert(e.path().filename().string());
  for (const auto& e : std::filesystem::directory_iterator(dir / "on")) files_on.insert(e.path().filename().string());
  EXPECT_EQ(files_off, files_on);  // the fields go into results.h5 / results.json, no extra file

  const std::set<std::string> root_off = RootObjects(dir / "off/results.h5");
  for (const char* group : {"fields", "outlet_fields", "transition_fields", "outlet_profile", "transition_height"})
    EXPECT_EQ(root_off.count(group), 0u) << group;
  const hid_t f = H5Fopen((dir / "off/results.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  EXPECT_FALSE(H5Exists(f, "/results/Q_profile_grains_per_s"));
  EXPECT_FALSE(H5Exists(f, "/results/fields_snapshots"));
  H5Fclose(f);
  nlohmann::json j;
  std::ifstream(dir / "off/results.json") >> j;
  EXPECT_FALSE(j.contains("fields"));
  // With [fields] but a run shorter than fields.start_s (0.2 s): the fields are there, empty.
  const std::set<std::string> root_on = RootObjects(dir / "on/results.h5");
  EXPECT_EQ(root_on.count("fields"), 1u);
  nlohmann::json jo;
  std::ifstream(dir / "on/results.json") >> jo;
  ASSERT_TRUE(jo.contains("fields"));
  EXPECT_EQ(jo["fields"]["snapshots"], 0);
  EXPECT_TRUE(jo["fields"]["outlet_profile"].is_null());
  EXPECT_NE(jo["fields"]["outlet_profile_message"].get<std::string>().find("before fields.start_s"), std::string::npos);
}

TEST(SceneFields, BadFieldsKeysAreInputErrors) {
  const std::string base = "[geometry]\noutlet_mm = 10\nbaffle_length_d = 5\nheight_mm = 100\nfill_height_mm = 60\n";
  const auto error = [&](const std::string& fields) {
    try {
      ParseScene(test::WithHopperKind(base + "[fields]\n" + fields), "f.toml");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_NE(error("interval_s = -1\n").find("f.toml:7: fields.interval_s = -1 violates"), std::string::npos);
  EXPECT_NE(error("kernel = \"box\"\n").find("lucy, gauss"), std::string::npos) << error("kernel = \"box\"\n");
  EXPECT_NE(error("outlet_width_mm = 20\n").find("outlet_width_mm <= outlet_mm"), std::string::npos);
  EXPECT_NE(error("transition_cell_mm = 20\n").find("at least 3 columns"), std::string::npos);
  EXPECT_NE(error("cel_mm = 2\n").find("fields.cel_mm"), std::string::npos);  // unknown key
  EXPECT_FALSE(ParseScene(test::WithHopperKind(base), "f.toml").fields.enabled);
  EXPECT_TRUE(ParseScene(test::WithHopperKind(base + "[fields]\n"), "f.toml").fields.enabled);
}

}  // namespace
}  // namespace hopper::sim
