// Synthetic bead videos with exact truth: the kinematic chain flow, the analytic renderer
// (single instants and motion-blurred exposures) and the comparison of detections with the truth
// (equations in exp/video/synthetic.hpp).
#include "exp/video/synthetic.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <tuple>

#include "core/error.hpp"
#include "exp/video/link.hpp"

namespace hopper::video {

bool KinematicOptions::Validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    *why = m;
    return false;
  };
  if (width_px < 16 || height_px < 16) return fail(fmt::format("kinematic frame {}x{} px violates width, height >= 16", width_px, height_px));
  if (!(diameter_px >= 3.0 && diameter_px <= 200.0)) return fail(fmt::format("kinematic.diameter_px = {} violates 3 <= diameter_px <= 200", diameter_px));
  if (!(gap >= 0.0 && gap <= 2.0)) return fail(fmt::format("kinematic.gap = {} violates 0 <= gap <= 2", gap));
  if (!(v_outlet_px_frame >= 0.0 && v_far_px_frame >= 0.0))
    return fail(fmt::format("kinematic speeds {} / {} px/frame violate speed >= 0", v_outlet_px_frame, v_far_px_frame));
  return true;
}

KinematicFlow::KinematicFlow(const KinematicOptions& options, std::uint64_t seed) : options_(options) {
  std::string why;
  if (!options_.Validate(&why)) throw InputError(why);
  if (options_.outlet_centre_px < 0) options_.outlet_centre_px = 0.5 * (options_.width_px - 1);
  if (options_.outlet_half_width_px <= 0) options_.outlet_half_width_px = 0.35 * options_.width_px;
  spacing_ = options_.diameter_px * (1.0 + options_.gap);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  // Columns cover [-d/2, W - 1 + d/2]; the first one starts at a random offset.
  const double x_first = -0.5 * options_.diameter_px + uniform(rng) * spacing_;
  for (double x = x_first; x <= options_.width_px - 1 + 0.5 * options_.diameter_px; x += spacing_) {
    x_.push_back(x);
    speed_.push_back(SpeedAt(x));
    phase_.push_back(uniform(rng) * spacing_);
  }
}

double KinematicFlow::SpeedAt(double x_px) const {
  const double u = (x_px - options_.outlet_centre_px) / options_.outlet_half_width_px;
  return options_.v_far_px_frame + (options_.v_outlet_px_frame - options_.v_far_px_frame) * std::sqrt(std::max(0.0, 1.0 - u * u));
}

TruthFrame KinematicFlow::At(double t) const {
  TruthFrame truth;
  truth.frame = static_cast<std::int64_t>(std::llround(t));
  const double d = options_.diameter_px;
  const double y_lo = -d, y_hi = options_.height_px - 1 + d;
  for (int c = 0; c < columns(); ++c) {
    const double base = phase_[c] + speed_[c] * t;  // y of bead n = base - n s
    const long n_lo = static_cast<long>(std::ceil((base - y_hi) / spacing_));
    const long n_hi = static_cast<long>(std::floor((base - y_lo) / spacing_));
    for (long n = n_lo; n <= n_hi; ++n) {
      truth.id.push_back(static_cast<std::int64_t>(c) * 100000000LL + (n + 50000000L));
      truth.x_px.push_back(x_[c]);
      truth.y_px.push_back(base - n * spacing_);
      truth.vx_px_frame.push_back(0.0);
      truth.vy_px_frame.push_back(speed_[c]);
    }
  }
  return truth;
}

double KinematicFlow::FlowRatePerFrame(double x0_px, double x1_px) const {
  double q = 0.0;
  for (int c = 0; c < columns(); ++c)
    if (x_[c] >= x0_px && x_[c] <= x1_px) q += speed_[c] / spacing_;
  return q;
}

bool RenderOptions::Validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    *why = m;
    return false;
  };
  if (bit_depth != 8 && bit_depth != 16) return fail(fmt::format("render.bit_depth = {} violates bit_depth in {{8, 16}}", bit_depth));
  if (!(transmission >= 0.0 && transmission < 1.0)) return fail(fmt::format("render.transmission = {} violates 0 <= transmission < 1", transmission));
  if (!(psf_sigma_px >= 0.0 && psf_sigma_px < 10.0)) return fail(fmt::format("render.psf_sigma_px = {} violates 0 <= psf_sigma_px < 10", psf_sigma_px));
  if (!(read_noise >= 0.0 && shot_gain >= 0.0)) return fail(fmt::format("render noise {} / {} violates noise >= 0", read_noise, shot_gain));
  if (!(exposure_fraction >= 0.0 && exposure_fraction <= 1.0))
    return fail(fmt::format("render.exposure_fraction = {} violates 0 <= exposure_fraction <= 1", exposure_fraction));
  if (!(lens_ring_transmission >= 0.0 && lens_ring_transmission < lens_centre_transmission && lens_centre_transmission <= 1.0))
    return fail(fmt::format("render.lens transmissions ring {} / centre {} violate 0 <= ring < centre <= 1", lens_ring_transmission,
                            lens_centre_transmission));
  if (!(lens_centre_fraction > 0.0 && lens_centre_fraction < 1.0))
    return fail(fmt::format("render.lens_centre_fraction = {} violates 0 < lens_centre_fraction < 1", lens_centre_fraction));
  if (motion_samples < 1) return fail(fmt::format("render.motion_samples = {} violates motion_samples >= 1", motion_samples));
  if (!(spot_sigma_fraction > 0.0 && spot_sigma_fraction < 0.5))
    return fail(fmt::format("render.spot_sigma_fraction = {} violates 0 < spot_sigma_fraction < 0.5", spot_sigma_fraction));
  for (const DarkLine& l : dark_lines) {
    if (!(std::hypot(l.x1_px - l.x0_px, l.y1_px - l.y0_px) > 0.0))
      return fail(fmt::format("render.dark_line through ({}, {}) and ({}, {}) needs two distinct points", l.x0_px, l.y0_px, l.x1_px, l.y1_px));
    if (!(l.width_px > 0.0 && l.transmission >= 0.0 && l.transmission < 1.0))
      return fail(fmt::format("render.dark_line width {} px, transmission {} violates width > 0, 0 <= transmission < 1", l.width_px,
                              l.transmission));
  }
  return true;
}

namespace {

// Multiplies the scene by the transmission of the dark bands (DarkLine).
void DrawDarkLines(const RenderOptions& o, cv::Mat& layer) {
  if (o.dark_lines.empty()) return;
  const double s_e = std::sqrt(o.psf_sigma_px * o.psf_sigma_px + 1.0 / 12.0);
  const double inv = 1.0 / (std::sqrt(2.0) * s_e);
  for (const DarkLine& l : o.dark_lines) {
    const double len = std::hypot(l.x1_px - l.x0_px, l.y1_px - l.y0_px);
    const double nx = -(l.y1_px - l.y0_px) / len, ny = (l.x1_px - l.x0_px) / len;  // unit normal
    for (int y = 0; y < layer.rows; ++y) {
      float* row = layer.ptr<float>(y);
      for (int x = 0; x < layer.cols; ++x) {
        const double dist = std::abs((x - l.x0_px) * nx + (y - l.y0_px) * ny);
        const double edge = 0.5 * std::erfc((dist - 0.5 * l.width_px) * inv);
        if (edge > 1e-7) row[x] *= static_cast<float>(1.0 - (1.0 - l.transmission) * edge);
      }
    }
  }
}

// Accumulates one instant of the scene into `layer` (CV_32F, 8-bit grey scale, no illumination
// or noise). Back-lit: layer holds the transmission product; front-lit: the additive scene.
// `diameters_px` holds one diameter for all beads or one per bead.
void DrawInstant(const std::vector<double>& xs, const std::vector<double>& ys, const std::vector<double>& diameters_px,
                 const RenderOptions& o, cv::Mat& layer, const std::vector<std::uint8_t>* lens = nullptr) {
  const double s_e = std::sqrt(o.psf_sigma_px * o.psf_sigma_px + 1.0 / 12.0);
  const double inv = 1.0 / (std::sqrt(2.0) * s_e);
  if (o.look == Look::kBackLit) {
    layer.setTo(1.0f);
  } else {
    layer.setTo(static_cast<float>(o.background_level));
  }
  for (std::size_t i = 0; i < xs.size(); ++i) {
    const double diameter_px = diameters_px.size() == 1 ? diameters_px[0] : diameters_px[i];
    const double r = 0.5 * diameter_px;
    const double spot_s = o.spot_sigma_fraction * diameter_px;
    const double reach = r + 4.0 * s_e + 1.0;
    const int x0 = std::max(0, static_cast<int>(std::floor(xs[i] - reach)));
    const int x1 = std::min(layer.cols - 1, static_cast<int>(std::ceil(xs[i] + reach)));
    const int y0 = std::max(0, static_cast<int>(std::floor(ys[i] - reach)));
    const int y1 = std::min(layer.rows - 1, static_cast<int>(std::ceil(ys[i] + reach)));
    for (int y = y0; y <= y1; ++y) {
      float* row = layer.ptr<float>(y);
      const double dy = y - ys[i];
      for (int x = x0; x <= x1; ++x) {
        const double dx = x - xs[i];
        const double rho = std::sqrt(dx * dx + dy * dy);
        if (rho > reach) continue;
        const double edge = 0.5 * std::erfc((rho - r) * inv);
        if (o.look == Look::kBackLit && lens && (*lens)[i]) {
          // A transparent bead focuses the back-light into a bright centre inside a dark ring.
          const double centre = 0.5 * std::erfc((rho - o.lens_centre_fraction * r) * inv);
          row[x] *= static_cast<float>(1.0 - (1.0 - o.lens_ring_transmission) * edge +
                                       (o.lens_centre_transmission - o.lens_ring_transmission) * centre);
        } else if (o.look == Look::kBackLit) {
          row[x] *= static_cast<float>(1.0 - (1.0 - o.transmission) * edge);
        } else {
          const double u = std::min(1.0, rho / r);
          const double shade = o.disc_level * (0.55 + 0.45 * std::sqrt(1.0 - u * u));
          const double spot = o.spot_level * std::exp(-0.5 * rho * rho / (spot_s * spot_s));
          row[x] += static_cast<float>(edge * (shade - o.background_level) + spot);
        }
      }
    }
  }
  DrawDarkLines(o, layer);
}

cv::Mat Finish(const cv::Mat& scene, const RenderOptions& o, std::mt19937_64& rng) {
  const double scale = o.bit_depth == 16 ? 257.0 : 1.0;
  const double max_value = o.bit_depth == 16 ? 65535.0 : 255.0;
  cv::Mat out(scene.size(), o.bit_depth == 16 ? CV_16UC1 : CV_8UC1);
  std::normal_distribution<double> normal(0.0, 1.0);
  const double w = scene.cols, h = scene.rows;
  const double r_max2 = 0.25 * (w * w + h * h);
  for (int y = 0; y < scene.rows; ++y) {
    const float* in = scene.ptr<float>(y);
    for (int x = 0; x < scene.cols; ++x) {
      const double cx = x - 0.5 * (w - 1), cy = y - 0.5 * (h - 1);
      const double illumination =
          1.0 + o.illumination_gradient * (x / (w - 1) - 0.5) - o.illumination_vignette * (cx * cx + cy * cy) / r_max2;
      double value = o.look == Look::kBackLit ? o.background_level * in[x] * illumination : in[x] * illumination;
      const double variance = o.read_noise * o.read_noise + o.shot_gain * std::max(0.0, value);
      value = (value + std::sqrt(variance) * normal(rng)) * scale;
      value = std::clamp(std::round(value), 0.0, max_value);
      if (o.bit_depth == 16)
        out.at<std::uint16_t>(y, x) = static_cast<std::uint16_t>(value);
      else
        out.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(value);
    }
  }
  return out;
}

void Check(const RenderOptions& o) {
  std::string why;
  if (!o.Validate(&why)) throw InputError(why);
}

}  // namespace

cv::Mat RenderPositions(const std::vector<double>& x_px, const std::vector<double>& y_px, double diameter_px,
                        cv::Size size, const RenderOptions& options, std::mt19937_64& rng) {
  Check(options);
  cv::Mat scene(size, CV_32FC1);
  DrawInstant(x_px, y_px, {diameter_px}, options, scene);
  return Finish(scene, options, rng);
}

cv::Mat RenderPositions(const std::vector<double>& x_px, const std::vector<double>& y_px,
                        const std::vector<double>& diameters_px, cv::Size size, const RenderOptions& options,
                        std::mt19937_64& rng) {
  Check(options);
  HOPPER_CHECK(diameters_px.size() == x_px.size() && y_px.size() == x_px.size()) << "one diameter per bead";
  cv::Mat scene(size, CV_32FC1);
  DrawInstant(x_px, y_px, diameters_px, options, scene);
  return Finish(scene, options, rng);
}

cv::Mat RenderPositions(const std::vector<double>& x_px, const std::vector<double>& y_px, const std::vector<double>& diameters_px,
                        const std::vector<std::uint8_t>& lens, cv::Size size, const RenderOptions& options, std::mt19937_64& rng) {
  Check(options);
  HOPPER_CHECK(diameters_px.size() == x_px.size() && y_px.size() == x_px.size() && lens.size() == x_px.size())
      << "one diameter and one lens flag per bead";
  cv::Mat scene(size, CV_32FC1);
  DrawInstant(x_px, y_px, diameters_px, options, scene, &lens);
  return Finish(scene, options, rng);
}

cv::Mat RenderExposure(const std::vector<BeadsAt>& instants, cv::Size size, const RenderOptions& options, std::mt19937_64& rng) {
  Check(options);
  HOPPER_CHECK(!instants.empty()) << "an exposure needs at least one instant";
  for (const BeadsAt& b : instants)
    HOPPER_CHECK(b.diameters_px.size() == b.x_px.size() && b.y_px.size() == b.x_px.size()) << "one diameter per bead";
  cv::Mat scene(size, CV_32FC1);
  if (instants.size() == 1) {  // no averaging: exactly RenderPositions
    DrawInstant(instants[0].x_px, instants[0].y_px, instants[0].diameters_px, options, scene);
    return Finish(scene, options, rng);
  }
  cv::Mat instant(size, CV_32FC1);
  scene.setTo(0.0f);
  for (const BeadsAt& b : instants) {
    DrawInstant(b.x_px, b.y_px, b.diameters_px, options, instant);
    scene += instant;
  }
  scene *= 1.0 / static_cast<double>(instants.size());
  return Finish(scene, options, rng);
}

cv::Mat Render(const KinematicFlow& flow, double t_frame, const RenderOptions& options, std::mt19937_64& rng) {
  Check(options);
  const cv::Size size(flow.options().width_px, flow.options().height_px);
  cv::Mat scene(size, CV_32FC1), instant(size, CV_32FC1);
  const int samples = options.exposure_fraction > 0.0 ? options.motion_samples : 1;
  scene.setTo(0.0f);
  for (int k = 0; k < samples; ++k) {
    // Instants symmetric about the frame time: the blur is centred on the true position.
    const double offset = samples == 1 ? 0.0 : options.exposure_fraction * ((k + 0.5) / samples - 0.5);
    const TruthFrame truth = flow.At(t_frame + offset);
    DrawInstant(truth.x_px, truth.y_px, {flow.options().diameter_px}, options, instant);
    scene += instant;
  }
  scene *= 1.0 / samples;
  return Finish(scene, options, rng);
}

void TruthMatch::Add(const TruthMatch& o) {
  truth += o.truth;
  matched += o.matched;
  detections += o.detections;
  unmatched_detections += o.unmatched_detections;
  sum_sq_px += o.sum_sq_px;
  sum_dx_px += o.sum_dx_px;
  sum_dy_px += o.sum_dy_px;
}

TruthMatch MatchToTruth(const TruthFrame& truth, const std::vector<double>& x_px, const std::vector<double>& y_px, cv::Size size,
                        double margin_px, double max_distance_px) {
  HOPPER_CHECK(x_px.size() == y_px.size()) << "one y per x";
  auto inside = [&](double x, double y) {
    return x >= margin_px && y >= margin_px && x <= size.width - 1 - margin_px && y <= size.height - 1 - margin_px;
  };
  // Candidate pairs (distance, detection, true bead), then nearest first.
  const std::vector<std::vector<int>> near = FindWithin(x_px, y_px, truth.x_px, truth.y_px, max_distance_px, CandidateSearch::kGrid);
  struct Pair {
    double distance;
    int detection, bead;
  };
  std::vector<Pair> pairs;
  for (std::size_t i = 0; i < near.size(); ++i)
    for (const int j : near[i])
      pairs.push_back({std::hypot(x_px[i] - truth.x_px[j], y_px[i] - truth.y_px[j]), static_cast<int>(i), j});
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    return a.distance != b.distance ? a.distance < b.distance : std::tie(a.detection, a.bead) < std::tie(b.detection, b.bead);
  });
  std::vector<int> bead_of(x_px.size(), -1), detection_of(truth.size(), -1);
  for (const Pair& p : pairs) {
    if (bead_of[p.detection] >= 0 || detection_of[p.bead] >= 0) continue;
    bead_of[p.detection] = p.bead;
    detection_of[p.bead] = p.detection;
  }
  TruthMatch m;
  for (std::size_t j = 0; j < truth.size(); ++j) {
    if (!inside(truth.x_px[j], truth.y_px[j])) continue;
    ++m.truth;
    const int i = detection_of[j];
    if (i < 0) continue;
    ++m.matched;
    const double dx = x_px[i] - truth.x_px[j], dy = y_px[i] - truth.y_px[j];
    m.sum_sq_px += dx * dx + dy * dy;
    m.sum_dx_px += dx;
    m.sum_dy_px += dy;
  }
  for (std::size_t i = 0; i < x_px.size(); ++i) {
    if (!inside(x_px[i], y_px[i])) continue;
    ++m.detections;
    if (bead_of[i] < 0) ++m.unmatched_detections;
  }
  return m;
}

TruthFrame TriangularPacking(cv::Size size, double spacing_px, double jitter_px, std::uint64_t seed) {
  HOPPER_CHECK(spacing_px > 0.0 && jitter_px >= 0.0) << "spacing " << spacing_px << " px, jitter " << jitter_px << " px";
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-jitter_px, jitter_px);
  TruthFrame t;
  const double row = spacing_px * std::sqrt(3.0) / 2.0;
  for (int r = 0; r * row < size.height + spacing_px; ++r)
    for (double x = (r & 1) * 0.5 * spacing_px; x < size.width + spacing_px; x += spacing_px) {
      t.id.push_back(static_cast<std::int64_t>(t.id.size()));
      t.x_px.push_back(x + jitter(rng));
      t.y_px.push_back(r * row + jitter(rng));
      t.vx_px_frame.push_back(0.0);
      t.vy_px_frame.push_back(0.0);
    }
  return t;
}

TruthFrame RandomPacking(cv::Size size, double diameter_px, double spacing_px, double jitter_px, std::uint64_t seed) {
  HOPPER_CHECK(spacing_px >= diameter_px + 2.0 * jitter_px) << "beads would overlap";
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-jitter_px, jitter_px);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  TruthFrame t;
  const double row_h = spacing_px * std::sqrt(3.0) / 2.0;
  const double ox = unit(rng) * spacing_px, oy = unit(rng) * row_h;
  std::int64_t id = 0;
  for (int row = -1; oy + row * row_h < size.height + diameter_px; ++row) {
    const double y = oy + row * row_h;
    const double shift = (row & 1) ? 0.5 * spacing_px : 0.0;
    for (double x = ox + shift - spacing_px; x < size.width + diameter_px; x += spacing_px) {
      t.id.push_back(id++);
      t.x_px.push_back(x + jitter(rng));
      t.y_px.push_back(y + jitter(rng));
      t.vx_px_frame.push_back(0.0);
      t.vy_px_frame.push_back(0.0);
    }
  }
  return t;
}

}  // namespace hopper::video
