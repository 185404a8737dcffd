// Outlet profiles from tracks (exp/video/outlet_profile.hpp) against the exact truth of the
// kinematic flow (exp/video/synthetic.hpp): vertical chains of beads spaced s apart moving down
// at v(x_c) = v_far + (v_outlet - v_far) sqrt(1 - ((x_c - x_o)/R)^2). With one chain per bin of
// width w = s (bins centred on the chains) the truth per bin is
//   v_y = -v(x_c)          (physical y up),
//   phi = pi d^2/4 / (s w) (a chain holds one bead per s of height),
//   J   = -v(x_c) / (s w)  grains/(m s) (one bead crosses each time the chain moves by s),
// and the normalised forms are the ratios to the centre chain's. The tracks are the truth itself
// (one track per bead) with Gaussian noise on the velocities, so v_y has a standard error.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/core.hpp>

#include "core/config.hpp"
#include "core/error.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/outlet_profile.hpp"
#include "exp/video/synthetic.hpp"
#include "exp/video/tracking.hpp"
#include "test_util.hpp"

namespace hopper::video {
namespace {

constexpr double kMPerPx = 2e-3 / 12.0;
constexpr double kFps = 1000.0;

struct Study {
  KinematicOptions k;
  OutletProfileOptions o;
  int first = 0, bins = 0;  // the chains in the bins
};

Study MakeSetup(const KinematicFlow& flow, const KinematicOptions& k, int first, int bins) {
  Study s;
  s.k = k;
  s.first = first;
  s.bins = bins;
  const double sp = flow.spacing_px();
  s.o.x0_m = (flow.ColumnX(first) - 0.5 * sp) * kMPerPx;
  s.o.x1_m = (flow.ColumnX(first + bins) - 0.5 * sp) * kMPerPx;
  s.o.bin_m = sp * kMPerPx;
  s.o.line_y_m = 30.0 * kMPerPx;  // 30 px above the bottom row (origin at y_px = height - 1)
  s.o.band_m = 2e-3;
  s.o.bead_diameter_m = k.diameter_px * kMPerPx;
  s.o.fps = kFps;
  return s;
}

VideoOutletProfile Accumulate(const KinematicFlow& flow, const KinematicOptions& k, const Study& s, int frames, double noise_m_s) {
  OutletProfileAccumulator acc(s.o);
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0.0, noise_m_s);
  for (int f = 0; f < frames; ++f) {
    const TruthFrame t = flow.At(f);
    TrackRows rows;
    rows.frame = f;
    rows.time_s = f / kFps;
    for (std::size_t i = 0; i < t.size(); ++i) {
      rows.track_id.push_back(t.id[i]);
      rows.x_px.push_back(t.x_px[i]);
      rows.y_px.push_back(t.y_px[i]);
      rows.x_m.push_back(t.x_px[i] * kMPerPx);
      rows.y_m.push_back((k.height_px - 1 - t.y_px[i]) * kMPerPx);
      rows.vx_m_s.push_back(0.0);
      rows.vy_m_s.push_back(-t.vy_px_frame[i] * kMPerPx * kFps + noise(rng));
      rows.confidence.push_back(1.0);
    }
    acc.Push(rows);
  }
  return acc.Result();
}

TEST(OutletProfile, KinematicFlowGivesTheTrueVelocityPackingAndFluxPerBin) {
  KinematicOptions k;
  k.width_px = 240, k.height_px = 120, k.v_outlet_px_frame = 3.0, k.v_far_px_frame = 0.3;
  const KinematicFlow flow(k, 5);
  const int bins = 9;
  // Nine chains centred on the outlet (the middle chain nearest x_o).
  int mid = 0;
  for (int c = 0; c < flow.columns(); ++c)
    if (std::abs(flow.ColumnX(c) - 0.5 * (k.width_px - 1)) < std::abs(flow.ColumnX(mid) - 0.5 * (k.width_px - 1))) mid = c;
  const Study s = MakeSetup(flow, k, mid - bins / 2, bins);
  const double noise = 0.05;  // m/s on every point
  const VideoOutletProfile r = Accumulate(flow, k, s, 3000, noise);
  ASSERT_TRUE(r.ok) << r.message;
  ASSERT_EQ(r.profile.x_m.size(), static_cast<std::size_t>(bins));
  EXPECT_EQ(r.frames, 3000);
  const double sp_m = flow.spacing_px() * kMPerPx, d_m = k.diameter_px * kMPerPx;
  const double phi_true = M_PI * d_m * d_m / 4.0 / (sp_m * sp_m);
  const double v_centre = flow.ColumnSpeed(mid) * kMPerPx * kFps;
  const double j_centre = -v_centre / (sp_m * sp_m);
  for (int b = 0; b < bins; ++b) {
    const int c = s.first + b;
    const double v_true = -flow.ColumnSpeed(c) * kMPerPx * kFps;  // m/s, y up
    EXPECT_NEAR(r.profile.x_m[b], flow.ColumnX(c) * kMPerPx, 1e-9);
    // v_y within three standard errors; the error is that of the noise over the points.
    const double vse = r.profile.vy_m_s_se[b];
    EXPECT_GT(vse, 0.3 * noise / std::sqrt(r.velocity_points[b]));
    EXPECT_LT(vse, 3.0 * noise / std::sqrt(r.velocity_points[b]));
    EXPECT_NEAR(r.profile.vy_m_s[b], v_true, 3.0 * vse) << "bin " << b;
    // phi: the chain's mean occupation of the cell (1 % for the finite number of frames).
    EXPECT_NEAR(r.profile.phi[b], phi_true, std::max(3.0 * r.profile.phi_se[b], 0.01 * phi_true)) << "bin " << b;
    // Number flux: crossings per second and metre; the truth count over the frames is exact up to one bead.
    const double j_true = v_true / (sp_m * sp_m);
    EXPECT_NEAR(r.number_flux_per_m_s[b], j_true, 1.0 / (r.duration_s * sp_m) + 1e-9) << "bin " << b;
    EXPECT_LT(std::abs(r.number_flux_per_m_s[b] - j_true), 2.0 * r.number_flux_se_per_m_s[b]);
    // Normalised forms (the simulation's definitions, cg::NormaliseOutletProfile).
    EXPECT_NEAR(r.profile.x_over_R[b], (flow.ColumnX(c) - flow.ColumnX(mid)) * kMPerPx / r.profile.radius_m, 1e-9);
    EXPECT_NEAR(r.profile.v_over_v_c[b], v_true / -v_centre, 3.0 * vse / v_centre + 3.0 * r.profile.vy_c_m_s_se / v_centre);
    EXPECT_NEAR(r.profile.phi_over_phi_c[b], 1.0, 0.02);
    EXPECT_NEAR(r.flux_over_flux_c[b], j_true / j_centre, 0.03);
  }
  EXPECT_NEAR(r.profile.vy_c_m_s, -v_centre, 3.0 * r.profile.vy_c_m_s_se);
  EXPECT_NEAR(r.profile.phi_c, phi_true, 0.01 * phi_true);
}

TEST(OutletProfile, NoTrackInTheBandIsReportedNotANumberInvented) {
  KinematicOptions k;
  k.width_px = 160, k.height_px = 100;
  const KinematicFlow flow(k, 3);
  Study s = MakeSetup(flow, k, 2, 5);
  s.o.line_y_m = 1.0;  // a metre above the frame: no bead ever in the band
  const VideoOutletProfile r = Accumulate(flow, k, s, 50, 0.0);
  EXPECT_FALSE(r.ok);
  EXPECT_NE(r.message.find("outlet centre"), std::string::npos) << r.message;
  for (std::size_t b = 0; b < r.crossings.size(); ++b) {
    EXPECT_EQ(r.crossings[b], 0);
    EXPECT_TRUE(std::isnan(r.profile.vy_m_s[b]));
    EXPECT_EQ(r.profile.phi[b], 0.0);
  }
}

TEST(OutletProfile, BadOptionsAreInputErrors) {
  OutletProfileOptions o{0.0, 0.002, 0.01, 0.005, 0.001, 0.002, 1000.0};  // x1 < x0
  std::string why;
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("x1"), std::string::npos) << why;
  EXPECT_THROW(OutletProfileAccumulator{o}, InputError);
  o = {0.0, 0.002, 0.0, 0.01, 0.02, 0.002, 1000.0};  // bin wider than the outlet
  EXPECT_FALSE(o.Validate(&why));
  EXPECT_NE(why.find("bin"), std::string::npos) << why;
}

// The [profile] table of track.toml: defaults from [outlet] and the bead diameter, read in the
// physical frame, errors naming file, key and rule.
TrackOptions ReadConfig(const std::string& tables) {
  static hopper::test::ScratchDir dir("video_outlet_profile_config");
  static bool written = false;
  if (!written) {
    const cv::Mat frame(40, 60, CV_8UC1, cv::Scalar(128));
    FrameSink sink(dir / "frames", "png", frame.size(), 100.0);
    sink.Write(frame);
    written = true;
  }
  FrameSource source(dir / "frames");
  const std::string text = "[video]\nfps = 500\n[scale]\nmm_per_px = 0.1667\n[detect]\ndiameter_px = 12\n" + tables;
  return ReadTrackOptions(ConfigFile::FromString(text, "t.toml"), source);
}

TEST(OutletProfileConfig, DefaultsComeFromTheOutletLineAndTheBead) {
  const TrackOptions o = ReadConfig("[outlet]\ny_px = 30\nx0_px = 10\nx1_px = 50\n");
  EXPECT_NEAR(o.profile.x0_m, 10 * 0.1667e-3, 1e-12);
  EXPECT_NEAR(o.profile.x1_m, 50 * 0.1667e-3, 1e-12);
  EXPECT_NEAR(o.profile.line_y_m, (39 - 30) * 0.1667e-3, 1e-12);  // origin at the bottom-left pixel, y up
  EXPECT_NEAR(o.profile.band_m, 2e-3, 1e-15);
  EXPECT_NEAR(o.profile.bin_m, 2e-3, 1e-15);
  const TrackOptions p = ReadConfig("[outlet]\ny_px = 30\n[profile]\nband_mm = 3\nbin_mm = 1\nx0_px = 20\nx1_px = 40\n");
  EXPECT_NEAR(p.profile.band_m, 3e-3, 1e-15);
  EXPECT_NEAR(p.profile.bin_m, 1e-3, 1e-15);
  EXPECT_NEAR(p.profile.x0_m, 20 * 0.1667e-3, 1e-12);
}

TEST(OutletProfileConfig, BadValuesAndAProfileWithoutOutletAreInputErrors) {
  auto message = [](const std::string& tables) {
    try {
      ReadConfig(tables);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  std::string m = message("[profile]\nband_mm = 2\n");
  EXPECT_NE(m.find("[outlet]"), std::string::npos) << m;
  m = message("[outlet]\ny_px = 30\n[profile]\nbin_mm = 50\n");
  EXPECT_NE(m.find("t.toml"), std::string::npos) << m;
  EXPECT_NE(m.find("bin_mm"), std::string::npos) << m;
  m = message("[outlet]\ny_px = 30\n[profile]\nband_mm = 0\n");
  EXPECT_NE(m.find("band_mm > 0"), std::string::npos) << m;
  m = message("[outlet]\ny_px = 30\n[profile]\nbinmm = 1\n");
  EXPECT_NE(m.find("binmm"), std::string::npos) << m;  // unknown key
}

}  // namespace
}  // namespace hopper::video
