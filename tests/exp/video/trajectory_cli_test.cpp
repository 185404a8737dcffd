// `hopper synth video --trajectory` end to end: an H5MD trajectory with known positions (written
// by sim::H5mdWriter) is rendered, tracked with `hopper track` and the detections compared with
// the known positions; bad inputs exit 2, name the file / dataset / value and write nothing.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cmath>
#include <filesystem>

#include "core/h5.hpp"
#include "core/provenance.hpp"
#include "sim/scene/h5md_writer.hpp"
#include "test_util.hpp"
#include "truth_compare.hpp"

namespace hopper::video {
namespace {

namespace fs = std::filesystem;
using hopper::test::RunHopper;

// Grains on a square lattice of pitch 2.2 mm (d = 2 mm) in a 24 x 30 mm box, falling at
// 0.1 m/s; 30 frames 2 ms apart (1.2 px/frame at 1/6 mm/px). Grains leaving through the bottom
// re-enter at the top (as the simulation's reinjection does); x_m/y_m(k) known exactly.
void WriteFallingLattice(const std::string& path) {
  std::vector<double> x0, y0;
  for (double y = 0.0011; y < 0.030; y += 0.0022)
    for (double x = 0.0015; x < 0.0235; x += 0.0022) x0.push_back(x), y0.push_back(y);
  const std::size_t n = x0.size();
  sim::H5mdWriter w(path, "trajectory.h5", MakeProvenance(), std::vector<double>(n, 0.001), {0.024, 0.030});
  std::vector<double> x(n), y(n), vx(n, 0.0), vy(n, -0.1);
  for (int k = 0; k < 30; ++k) {
    for (std::size_t i = 0; i < n; ++i) {
      x[i] = x0[i];
      y[i] = y0[i] - 0.1 * 0.002 * k;
      if (y[i] < 0.0) y[i] += 0.0308;  // 14 rows of 2.2 mm: the lattice wraps onto itself
    }
    w.WriteFrame(k, 0.002 * k, x, y, vx, vy);
  }
  w.Close();
}

TEST(SynthVideoTrajectoryCli, RendersTracksAndRecoversTheKnownPositions) {
  hopper::test::ScratchDir dir("video_traj_cli");
  WriteFallingLattice(dir / "trajectory.h5");
  for (const char* look : {"backlit", "frontlit"}) {
    const std::string out = dir / look;
    const auto r = RunHopper(fmt::format("--quiet synth video --trajectory {} --mm-per-px {} --look {} --out {}", dir / "trajectory.h5",
                                         1.0 / 6.0, look, out));
    ASSERT_EQ(r.status, 0) << r.err;
    H5File truth = H5File::OpenRead(out + "/truth.h5");
    EXPECT_NEAR(H5GetDoubleAttribute(truth.id(), "/", "fps"), 500.0, 1e-6);
    EXPECT_EQ(H5GetDoubleAttribute(truth.id(), "/", "width_px"), 145.0);   // 24 mm / (1/6 mm) + 1
    EXPECT_EQ(H5GetDoubleAttribute(truth.id(), "/", "height_px"), 181.0);  // 30 mm / (1/6 mm) + 1
    const auto t = RunHopper(fmt::format("--quiet track {}/clip.mkv --config {}/track.toml --out {}/out/tracks.h5", out, out, out));
    ASSERT_EQ(t.status, 0) << t.err;
    const test::TruthComparison c = test::CompareTracksWithTruth(out + "/out/tracks.h5", out + "/truth.h5", 12.0, 3.0);
    EXPECT_EQ(c.frames, 30);
    EXPECT_GT(c.truth, 30 * 60);
    EXPECT_EQ(c.matched, c.truth) << look;
    EXPECT_LT(c.rms_px, 0.1) << look;
    RecordProperty(fmt::format("rms_px_{}", look), std::to_string(c.rms_px));
  }
}

TEST(SynthVideoTrajectoryCli, BadInputsExitTwoAndWriteNothing) {
  hopper::test::ScratchDir dir("video_traj_cli_bad");
  WriteFallingLattice(dir / "trajectory.h5");
  {
    H5File f = H5File::Create(dir / "plain.h5");
    H5WriteDoubles(f.id(), "/x", {1.0}, {1}, "m");
  }
  {
    H5File f = H5File::Create(dir / "noradius.h5");
    H5EnsureGroup(f.id(), "/h5md");
    H5WriteDoubles(f.id(), "/particles/all/position/value", std::vector<double>(12, 0.0), {2, 3, 2}, "m");
    H5WriteDoubles(f.id(), "/particles/all/position/time", {0.0, 0.1}, {2}, "s");
  }
  struct Case {
    std::string args, expect;
  };
  const std::string good = dir / "trajectory.h5";
  const std::vector<Case> cases = {
      {"--trajectory " + dir / "missing.h5" + " --mm-per-px 0.1667", "missing.h5: no such file"},
      {"--trajectory " + dir / "plain.h5" + " --mm-per-px 0.1667", "not an H5MD"},
      {"--trajectory " + dir / "noradius.h5" + " --mm-per-px 0.1667", "/particles/all/radius is missing"},
      {"--trajectory " + good + " --mm-per-px -2", "mm_per_px = -2"},
      {"--trajectory " + good + " --mm-per-px 5", "--mm-per-px = 5"},
      {"--trajectory " + good + " --mm-per-px 0.1667 --fps 100", "come from the trajectory"},
      {"--trajectory " + good + " --mm-per-px 0.1667 --frames 31", "--frames = 31"},
      {"--trajectory " + good + " --mm-per-px 0.1667 --line-y-m 0.5", "--line-y-m = 0.5"},
  };
  for (const Case& c : cases) {
    const std::string out = dir / "bad";
    const auto r = RunHopper(fmt::format("--quiet synth video {} --out {}", c.args, out));
    EXPECT_EQ(r.status, 2) << c.args << ": " << r.err;
    EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.args;
  }
}

}  // namespace
}  // namespace hopper::video
