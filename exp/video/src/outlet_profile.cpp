// Outlet profiles from tracks (definitions in exp/video/outlet_profile.hpp).
#include "exp/video/outlet_profile.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/block_error.hpp"
#include "core/crossing_line.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/output.hpp"
#include "core/units.hpp"
#include "core/numbers.hpp"

namespace hopper::video {
namespace {


double Mean(const std::vector<double>& v) {
  double s = 0.0;
  for (double x : v) s += x;
  return v.empty() ? kNaN : s / static_cast<double>(v.size());
}

// Standard error of the mean of per-frame values by blocking (core/block_error.hpp); NaN for a
// series shorter than blocking accepts.
double BlockSe(const std::vector<double>& v) {
  if (v.size() < kBlockingMinValues) return kNaN;
  return BlockingStandardError(v).StandardErrorOfAll(v.size());
}

}  // namespace

bool OutletProfileOptions::Validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    *why = "outlet profile: " + m;
    return false;
  };
  if (!(x1_m > x0_m)) return fail(fmt::format("x1 = {} m violates x1 > x0 = {} m", x1_m, x0_m));
  if (!(band_m > 0)) return fail(fmt::format("band = {} m violates band > 0", band_m));
  if (!(bin_m > 0 && bin_m <= x1_m - x0_m)) return fail(fmt::format("bin = {} m violates 0 < bin <= x1 - x0 = {} m", bin_m, x1_m - x0_m));
  if (!(bead_diameter_m > 0)) return fail(fmt::format("bead diameter = {} m violates diameter > 0", bead_diameter_m));
  if (!(fps > 0)) return fail(fmt::format("fps = {} violates fps > 0", fps));
  if (!std::isfinite(line_y_m)) return fail("the outlet line y is not finite");
  return true;
}

OutletProfileOptions ReadOutletProfileOptions(const ConfigTable& root, const PixelScale& scale, const OutletLine& outlet,
                                              double bead_diameter_m) {
  const ConfigTable profile = root.Table("profile");
  OutletProfileOptions p;
  p.line_y_m = scale.YToM(outlet.y_px);
  p.band_m = MmToM(profile.Double("band_mm", MToMm(bead_diameter_m)));
  profile.Check("band_mm", p.band_m > 0, "band_mm > 0");
  const double x0_px = profile.Double("x0_px", outlet.x0_px), x1_px = profile.Double("x1_px", outlet.x1_px);
  profile.Check("x1_px", x1_px > x0_px, "x1_px > x0_px");
  p.x0_m = scale.XToM(x0_px);
  p.x1_m = scale.XToM(x1_px);
  p.bin_m = MmToM(profile.Double("bin_mm", MToMm(bead_diameter_m)));
  profile.Check("bin_mm", p.bin_m > 0 && p.bin_m <= p.x1_m - p.x0_m,
                fmt::format("0 < bin_mm <= the outlet width {:.4g} mm", MToMm(p.x1_m - p.x0_m)));
  p.bead_diameter_m = bead_diameter_m;
  p.fps = scale.fps;
  return p;
}

OutletProfileAccumulator::OutletProfileAccumulator(const OutletProfileOptions& options) : o_(options) {
  std::string why;
  if (!o_.Validate(&why)) throw InputError(why);
  bins_ = std::max(1, static_cast<int>(std::lround((o_.x1_m - o_.x0_m) / o_.bin_m)));
  bin_m_ = (o_.x1_m - o_.x0_m) / bins_;
  count_.resize(bins_);
  cross_.resize(bins_);
  velocity_.resize(bins_);
}

int OutletProfileAccumulator::Bin(double x_m) const {
  if (!(x_m >= o_.x0_m && x_m < o_.x1_m)) return -1;
  return std::min(bins_ - 1, static_cast<int>((x_m - o_.x0_m) / bin_m_));
}

void OutletProfileAccumulator::Push(const TrackRows& rows) {
  for (int b = 0; b < bins_; ++b) {
    count_[b].push_back(0.0);
    cross_[b].push_back(0.0);
  }
  const double y_top = o_.line_y_m + o_.band_m;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const double x = rows.x_m[i], y = rows.y_m[i];
    const std::int64_t id = rows.track_id[i];
    if (y >= o_.line_y_m && y < y_top) {
      const int b = Bin(x);
      if (b >= 0) {
        count_[b].back() += 1.0;
        if (std::isfinite(rows.vy_m_s[i])) {
          Cluster& c = velocity_[b][id];
          c.sum += rows.vy_m_s[i];
          ++c.n;
        }
      }
    }
    // Crossings of the line by the rule of core/crossing_line.hpp (down +1, back up -1, as the
    // video's outlet counter and the simulation's), binned at the x where the track crosses.
    const auto it = last_.find(id);
    if (it != last_.end()) {
      const CrossingLine line{o_.line_y_m};
      const int crossing = line.Crossing(it->second.x, it->second.y, x, y);
      if (crossing != 0) {
        const double t = (it->second.y - o_.line_y_m) / (it->second.y - y);
        const int b = Bin(it->second.x + t * (x - it->second.x));
        if (b >= 0) cross_[b].back() += crossing;
      }
    }
    last_[id] = {x, y, rows.frame};
  }
  ++frames_;
  // Tracks not seen for long have ended (their next point is at most memory + 1 frames away).
  if (frames_ % 512 == 0)
    for (auto it = last_.begin(); it != last_.end();) it = rows.frame - it->second.frame > 512 ? last_.erase(it) : std::next(it);
}

VideoOutletProfile OutletProfileAccumulator::Result() const {
  VideoOutletProfile r;
  r.options = o_;
  r.bin_m = bin_m_;
  r.frames = frames_;
  r.duration_s = frames_ / o_.fps;
  cg::OutletProfile& p = r.profile;
  p.centre_x_m = 0.5 * (o_.x0_m + o_.x1_m);
  p.radius_m = 0.5 * (o_.x1_m - o_.x0_m);
  p.y_band_m = o_.line_y_m + 0.5 * o_.band_m;
  const double bead_area = M_PI * o_.bead_diameter_m * o_.bead_diameter_m / 4.0;
  const double phi_per_bead = bead_area / (bin_m_ * o_.band_m);
  for (int b = 0; b < bins_; ++b) {
    p.x_m.push_back(o_.x0_m + (b + 0.5) * bin_m_);
    // phi: per-frame values, mean and block standard error.
    std::vector<double> phi(count_[b].size());
    for (std::size_t k = 0; k < phi.size(); ++k) phi[k] = count_[b][k] * phi_per_bead;
    p.phi.push_back(Mean(phi));
    p.phi_se.push_back(BlockSe(phi));
    // v_y: mean over points, standard error clustered by track.
    double sum = 0.0;
    std::int64_t n = 0;
    for (const auto& [id, c] : velocity_[b]) sum += c.sum, n += c.n;
    const double v = n > 0 ? sum / static_cast<double>(n) : kNaN;
    const std::size_t tracks = velocity_[b].size();
    double ss = 0.0;
    for (const auto& [id, c] : velocity_[b]) ss += (c.sum - c.n * v) * (c.sum - c.n * v);
    p.vy_m_s.push_back(v);
    p.vy_m_s_se.push_back(tracks >= 2 ? std::sqrt(ss * tracks / (tracks - 1.0)) / static_cast<double>(n) : kNaN);
    r.velocity_points.push_back(n);
    r.velocity_tracks.push_back(static_cast<std::int64_t>(tracks));
    // Number flux from the crossings.
    double crossings = 0.0;
    for (double c : cross_[b]) crossings += c;
    const double scale = r.duration_s > 0 ? 1.0 / (r.duration_s * bin_m_) : kNaN;
    const double block_se = BlockSe(cross_[b]) * o_.fps / bin_m_;  // per-frame counts -> per second
    r.crossings.push_back(static_cast<std::int64_t>(crossings));
    r.number_flux_per_m_s.push_back(-crossings * scale);
    r.number_flux_se_per_m_s.push_back(std::max(std::isfinite(block_se) ? block_se : 0.0, std::sqrt(std::max(crossings, 0.0)) * scale));
  }
  cg::CentreValue(p.x_m, r.number_flux_per_m_s, r.number_flux_se_per_m_s, p.centre_x_m, &r.number_flux_c_per_m_s,
                  &r.number_flux_c_se_per_m_s);
  for (double j : r.number_flux_per_m_s) r.flux_over_flux_c.push_back(j / r.number_flux_c_per_m_s);
  try {
    cg::NormaliseOutletProfile(&p);
    if (!std::isfinite(p.vy_c_m_s)) throw InputError("outlet profile: no tracked velocity in the bins next to the outlet centre");
    r.janda = cg::FitJanda(p, 0.9);
    r.ok = true;
  } catch (const InputError& e) {
    r.message = e.what();
    r.janda.message = "no Janda fit: " + r.message;
    p.x_over_R.clear(), p.phi_over_phi_c.clear(), p.v_over_v_c.clear();
    for (std::size_t k = 0; k < p.x_m.size(); ++k) {
      p.x_over_R.push_back((p.x_m[k] - p.centre_x_m) / p.radius_m);
      p.phi_over_phi_c.push_back(kNaN);
      p.v_over_v_c.push_back(kNaN);
    }
  }
  return r;
}

void WriteOutletProfileH5(hid_t file, const std::string& group, const VideoOutletProfile& r) {
  const cg::OutletProfile& p = r.profile;
  H5EnsureGroup(file, group);
  auto attr = [&](const char* name, double v) { H5SetAttribute(file, group, name, v); };
  attr("centre_x_m", p.centre_x_m), attr("radius_m", p.radius_m), attr("y_band_m", p.y_band_m);
  attr("line_y_m", r.options.line_y_m), attr("band_m", r.options.band_m), attr("bin_m", r.bin_m);
  attr("duration_s", r.duration_s), attr("bead_diameter_m", r.options.bead_diameter_m);
  attr("phi_c", p.phi_c), attr("phi_c_se", p.phi_c_se), attr("vy_c_m_s", p.vy_c_m_s), attr("vy_c_m_s_se", p.vy_c_m_s_se);
  attr("number_flux_c_per_m_s", r.number_flux_c_per_m_s), attr("number_flux_c_se_per_m_s", r.number_flux_c_se_per_m_s);
  H5SetAttribute(file, group, "frames", r.frames);
  H5SetAttribute(file, group, "ok", static_cast<std::int64_t>(r.ok ? 1 : 0));
  H5SetAttribute(file, group, "message", r.message);
  H5SetAttribute(file, group, "janda_ok", static_cast<std::int64_t>(r.janda.ok ? 1 : 0));
  H5SetAttribute(file, group, "janda_message", r.janda.message);
  attr("janda_nu", r.janda.nu), attr("janda_nu_se", r.janda.nu_se), attr("janda_phi_c", r.janda.phi_c);
  attr("janda_phi_c_se", r.janda.phi_c_se), attr("janda_chi2_per_dof", r.janda.chi2_per_dof);
  H5SetAttribute(file, group, "janda_points", static_cast<std::int64_t>(r.janda.points));
  attr("janda_v_rms_deviation", r.janda.v_rms_deviation);
  const hsize_t n = p.x_m.size();
  auto d = [&](const char* name, const std::vector<double>& v, const char* unit) { H5WriteDoubles(file, group + "/" + name, v, {n}, unit); };
  auto i = [&](const char* name, const std::vector<std::int64_t>& v) { H5WriteInts(file, group + "/" + name, v, {n}, "1"); };
  d("x_m", p.x_m, "m"), d("x_over_R", p.x_over_R, "1");
  d("packing_fraction", p.phi, "1"), d("packing_fraction_se", p.phi_se, "1"), d("phi_over_phi_c", p.phi_over_phi_c, "1");
  d("vy_m_s", p.vy_m_s, "m/s"), d("vy_m_s_se", p.vy_m_s_se, "m/s"), d("v_over_v_c", p.v_over_v_c, "1");
  d("number_flux_per_m_s", r.number_flux_per_m_s, "1/(m s)"), d("number_flux_per_m_s_se", r.number_flux_se_per_m_s, "1/(m s)");
  d("flux_over_flux_c", r.flux_over_flux_c, "1");
  i("crossings", r.crossings), i("velocity_points", r.velocity_points), i("velocity_tracks", r.velocity_tracks);
}

void WriteOutletProfileCsv(const std::string& path, const VideoOutletProfile& r, bool force) {
  const cg::OutletProfile& p = r.profile;
  CsvTable t;
  t.comments = {
      "outlet profile from tracks (exp/video/outlet_profile.hpp): beads in the band above the outlet line, binned by x",
      fmt::format("outlet line y = {} mm, band {} mm, outlet x = [{}, {}) mm (centre {} mm, R = {} mm), {} bins of {} mm",
                  r.options.line_y_m * 1e3, r.options.band_m * 1e3, r.options.x0_m * 1e3, r.options.x1_m * 1e3, p.centre_x_m * 1e3,
                  p.radius_m * 1e3, p.x_m.size(), r.bin_m * 1e3),
      fmt::format("{} frames = {} s, bead diameter {} mm; number flux negative downwards", r.frames, r.duration_s,
                  r.options.bead_diameter_m * 1e3),
      fmt::format("centre values: phi_c = {} +- {}, v_c = {} +- {} m/s, J_c = {} +- {} grains/(mm s)", p.phi_c, p.phi_c_se, p.vy_c_m_s,
                  p.vy_c_m_s_se, r.number_flux_c_per_m_s * 1e-3, r.number_flux_c_se_per_m_s * 1e-3),
      r.janda.ok ? fmt::format("Janda nu = {} +- {} ({} bins within |x/R| <= 0.9)", r.janda.nu, r.janda.nu_se, r.janda.points)
                 : r.janda.message};
  t.columns = {"x_mm", "x_over_R", "vy_m_s", "vy_se_m_s", "phi", "phi_se", "number_flux_grains_per_mm_s",
               "number_flux_se_grains_per_mm_s", "v_over_v_c", "phi_over_phi_c", "flux_over_flux_c", "crossings",
               "velocity_points", "velocity_tracks"};
  for (std::size_t k = 0; k < p.x_m.size(); ++k)
    t.rows.push_back({CsvNumber(p.x_m[k] * 1e3), CsvNumber(p.x_over_R[k]), CsvNumber(p.vy_m_s[k]), CsvNumber(p.vy_m_s_se[k]),
                      CsvNumber(p.phi[k]), CsvNumber(p.phi_se[k]), CsvNumber(r.number_flux_per_m_s[k] * 1e-3),
                      CsvNumber(r.number_flux_se_per_m_s[k] * 1e-3), CsvNumber(p.v_over_v_c[k]), CsvNumber(p.phi_over_phi_c[k]),
                      CsvNumber(r.flux_over_flux_c[k]), std::to_string(r.crossings[k]), std::to_string(r.velocity_points[k]),
                      std::to_string(r.velocity_tracks[k])});
  WriteCsvAtomic(path, t, force);
}

}  // namespace hopper::video
