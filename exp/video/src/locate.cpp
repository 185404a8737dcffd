// Bead detection: normalisation by the local brightness envelope, matched filtering, local
// maxima and centroid refinement with neighbour subtraction (see exp/video/locate.hpp).
#include "exp/video/locate.hpp"

#include <fmt/format.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/error.hpp"

namespace hopper::video {

bool ParseLook(std::string_view text, Look* look) {
  if (text == "backlit") {
    *look = Look::kBackLit;
    return true;
  }
  if (text == "frontlit") {
    *look = Look::kFrontLit;
    return true;
  }
  return false;
}

const char* ToString(Look look) { return look == Look::kBackLit ? "backlit" : "frontlit"; }

bool LocateOptions::Validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    *why = m;
    return false;
  };
  if (!(diameter_px >= 3.0 && diameter_px <= 200.0))
    return fail(fmt::format("detect.diameter_px = {} violates 3 <= diameter_px <= 200", diameter_px));
  if (!(min_separation_px >= 0.0 && min_separation_px <= 2.0 * diameter_px))
    return fail(fmt::format("detect.min_separation_px = {} violates 0 <= min_separation_px <= 2 diameter_px", min_separation_px));
  if (!(min_signal >= 0.0 && min_signal < 1.0)) return fail(fmt::format("detect.min_signal = {} violates 0 <= min_signal < 1", min_signal));
  if (!(edge_sigma_px > 0.0 && edge_sigma_px < 0.25 * diameter_px))
    return fail(fmt::format("detect.edge_sigma_px = {} violates 0 < edge_sigma_px < diameter_px / 4", edge_sigma_px));
  if (!(spot_sigma_px >= 0.0 && spot_sigma_px < 0.5 * diameter_px))
    return fail(fmt::format("detect.spot_sigma_px = {} violates 0 <= spot_sigma_px < diameter_px / 2", spot_sigma_px));
  if (refine_iterations < 1 || refine_iterations > 50)
    return fail(fmt::format("detect.refine_iterations = {} violates 1 <= refine_iterations <= 50", refine_iterations));
  if (!mask.empty() && mask.type() != CV_8UC1) return fail("detect.mask must be an 8-bit single-channel image");
  return true;
}

namespace {

int Odd(double v) {
  const int n = std::max(1, static_cast<int>(std::lround(v)));
  return n | 1;
}

// Converts any supported frame to CV_32F in [0, 1].
void ToFloat(const cv::Mat& frame, cv::Mat* out) {
  switch (frame.type()) {
    case CV_8UC1:
      frame.convertTo(*out, CV_32F, 1.0 / 255.0);
      break;
    case CV_16UC1:
      frame.convertTo(*out, CV_32F, 1.0 / 65535.0);
      break;
    case CV_32FC1:
      frame.copyTo(*out);
      break;
    default:
      throw InputError(fmt::format("frame type {} is not supported: expected one channel of 8 or 16 bit (CV_8UC1 / CV_16UC1) or CV_32FC1",
                                   frame.type()));
  }
}

// Local brightness envelope: maxima over blocks of ~d, dilated 3x3 and smoothed, then
// interpolated back to full size (cheap and independent of the bead density).
void Envelope(const cv::Mat& image, double diameter_px, cv::Mat* envelope) {
  const int b = std::max(2, static_cast<int>(std::lround(diameter_px)));
  const int bw = (image.cols + b - 1) / b, bh = (image.rows + b - 1) / b;
  cv::Mat blocks(bh, bw, CV_32F, cv::Scalar(0.0f));
  for (int y = 0; y < image.rows; ++y) {
    const float* row = image.ptr<float>(y);
    float* brow = blocks.ptr<float>(y / b);
    for (int bx = 0; bx < bw; ++bx) {
      const int x0 = bx * b, x1 = std::min(image.cols, x0 + b);
      brow[bx] = std::max(brow[bx], *std::max_element(row + x0, row + x1));
    }
  }
  cv::dilate(blocks, blocks, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  cv::blur(blocks, blocks, cv::Size(3, 3), cv::Point(-1, -1), cv::BORDER_REPLICATE);
  cv::resize(blocks, *envelope, image.size(), 0, 0, cv::INTER_LINEAR);
  cv::max(*envelope, 1e-6, *envelope);
}

// Radial bead profile tabulated in rho, normalised to 1 on the plateau. With the edge
// e(rho) = 0.5 erfc((rho - r) / (sqrt(2) s)) and a bead absorbing the fraction a of the light,
// the optical density of one bead is -ln(1 - a e(rho)); the table holds that over -ln(1 - a).
// Optical densities of overlapping shadows add (Beer-Lambert), so a sum of such profiles
// models a dense packing exactly where their edges meet; a = 0 gives e(rho) itself.
struct EdgeTable {
  static constexpr double kStep = 1.0 / 64.0;
  EdgeTable(double r, double s, double reach, double a) : reach_(reach) {
    const int n = static_cast<int>(reach / kStep) + 2;
    values_.resize(n);
    for (int i = 0; i < n; ++i) {
      const double e = 0.5 * std::erfc((i * kStep - r) / (std::sqrt(2.0) * s));
      values_[i] = a > 1e-6 ? -std::log(1.0 - a * e) / -std::log(1.0 - a) : e;
    }
    BuildSquared();
  }
  double operator()(double rho) const {
    if (rho >= reach_) return 0.0;
    const double u = rho / kStep;
    const int i = static_cast<int>(u);
    const double f = u - i;
    return values_[i] * (1.0 - f) + values_[i + 1] * f;
  }
  // The same profile looked up by the squared distance (no square root in the pixel loops);
  // the table in rho^2 has steps of 1/32 px^2, i.e. < 0.003 px in rho beyond rho = 6 px, where
  // the edge lies, and coarser only on the flat plateau.
  float AtSquared(float rho2) const {
    if (rho2 >= reach2_) return 0.0f;
    const float u = rho2 * kInvStep2;
    const int i = static_cast<int>(u);
    const float f = u - i;
    return squared_[i] * (1.0f - f) + squared_[i + 1] * f;
  }
  void BuildSquared() {
    reach2_ = static_cast<float>(reach_ * reach_);
    const int n = static_cast<int>(reach2_ * kInvStep2) + 2;
    squared_.resize(n);
    for (int i = 0; i < n; ++i) squared_[i] = static_cast<float>((*this)(std::sqrt(i / kInvStep2)));
  }
  static constexpr float kInvStep2 = 32.0f;
  double reach_;
  float reach2_ = 0.0f;
  std::vector<double> values_;
  std::vector<float> squared_;
};

// Adds (sign = +1) or removes (-1) bead model A * edge(|p - c|) to/from `model`.
void Splat(cv::Mat& model, double cx, double cy, double amplitude, const EdgeTable& edge, double sign) {
  const double reach = edge.reach_;
  const int x0 = std::max(0, static_cast<int>(std::floor(cx - reach)));
  const int x1 = std::min(model.cols - 1, static_cast<int>(std::ceil(cx + reach)));
  const int y0 = std::max(0, static_cast<int>(std::floor(cy - reach)));
  const int y1 = std::min(model.rows - 1, static_cast<int>(std::ceil(cy + reach)));
  for (int y = y0; y <= y1; ++y) {
    float* row = model.ptr<float>(y);
    const float dy = static_cast<float>(y - cy);
    const float a = static_cast<float>(sign * amplitude);
    for (int x = x0; x <= x1; ++x) {
      const float dx = static_cast<float>(x - cx);
      row[x] += a * edge.AtSquared(dx * dx + dy * dy);
    }
  }
}

// One centroid step of `values` (minus `subtract` if given, plus own model) in a disc window
// of radius w around (cx, cy), with fractional weights at the rim and the ring mean as baseline.
struct OwnModel {
  const EdgeTable* edge = nullptr;  // null: no model subtraction
  double x = 0.0, y = 0.0, amplitude = 0.0;
};

// Iterative centroid of `values` (minus the neighbours' model: model - own bead, when given) in a
// disc window of radius w, with fractional weights at the rim and the mean over the ring
// [w + 0.5, w + 1.5) as baseline. The residual is extracted once into a patch around the start
// (the own model is fixed during a pass); iterations stop when a step is below 1e-3 px, or keep
// the last estimate when the window would leave the patch or the bead (a step above r).
void RefineCentroid(const cv::Mat& values, const cv::Mat* model, const OwnModel& own, double w, double r, int iterations,
                    std::vector<float>* patch, double* cx, double* cy) {
  constexpr double kMaxShift = 2.0;
  const double reach = w + 1.5 + kMaxShift;
  const double sx = *cx, sy = *cy;
  const int x0 = std::max(0, static_cast<int>(std::floor(sx - reach)));
  const int x1 = std::min(values.cols - 1, static_cast<int>(std::ceil(sx + reach)));
  const int y0 = std::max(0, static_cast<int>(std::floor(sy - reach)));
  const int y1 = std::min(values.rows - 1, static_cast<int>(std::ceil(sy + reach)));
  const int pw = x1 - x0 + 1;
  patch->resize(static_cast<std::size_t>(pw) * (y1 - y0 + 1));
  for (int y = y0; y <= y1; ++y) {
    const float* row = values.ptr<float>(y);
    const float* mrow = model ? model->ptr<float>(y) : nullptr;
    float* out = patch->data() + static_cast<std::size_t>(y - y0) * pw;
    const float ody = static_cast<float>(y - own.y);
    const float amplitude = static_cast<float>(own.amplitude);
    for (int x = x0; x <= x1; ++x) {
      float v = row[x];
      if (mrow) {
        // Residual after removing the model of the neighbours: N - (model - own bead).
        const float odx = static_cast<float>(x - own.x);
        v -= mrow[x] - amplitude * own.edge->AtSquared(odx * odx + ody * ody);
      }
      out[x - x0] = v;
    }
  }
  const double inner2 = (w - 0.5) * (w - 0.5), outer2 = (w + 1.5) * (w + 1.5);
  double x = sx, y = sy;
  for (int it = 0; it < iterations; ++it) {
    double ring_sum = 0.0, ring_n = 0.0, m = 0.0, mx = 0.0, my = 0.0, area = 0.0;
    const int wy0 = std::max(y0, static_cast<int>(std::floor(y - w - 1.5))), wy1 = std::min(y1, static_cast<int>(std::ceil(y + w + 1.5)));
    const int wx0 = std::max(x0, static_cast<int>(std::floor(x - w - 1.5))), wx1 = std::min(x1, static_cast<int>(std::ceil(x + w + 1.5)));
    for (int yy = wy0; yy <= wy1; ++yy) {
      const float* row = patch->data() + static_cast<std::size_t>(yy - y0) * pw - x0;
      const double dy = yy - y;
      for (int xx = wx0; xx <= wx1; ++xx) {
        const double dx = xx - x;
        const double d2 = dx * dx + dy * dy;
        if (d2 >= outer2) continue;
        const double v = row[xx];
        double cover = 1.0;
        if (d2 > inner2) {
          const double rho = std::sqrt(d2);
          cover = std::clamp(w + 0.5 - rho, 0.0, 1.0);
          if (rho >= w + 0.5) {
            ring_sum += v;
            ring_n += 1.0;
          }
        }
        if (cover > 0.0) {
          m += cover * v;
          mx += cover * v * dx;
          my += cover * v * dy;
          area += cover;
        }
      }
    }
    // Baseline removal: sum cover (v - b) (x - c) = mx, since the window's first moment about
    // its own centre vanishes; only the zeroth moment changes.
    const double base = ring_n > 0 ? ring_sum / ring_n : 0.0;
    const double mass = m - base * area;
    if (!(mass > 1e-9)) break;
    const double nx = x + mx / mass, ny = y + my / mass;
    if (!std::isfinite(nx) || !std::isfinite(ny) || std::hypot(nx - sx, ny - sy) > std::min(r, kMaxShift)) break;
    const double step = std::hypot(nx - x, ny - y);
    x = nx;
    y = ny;
    if (step < 1e-3) break;
  }
  *cx = x;
  *cy = y;
}

}  // namespace

Detections Locate(const cv::Mat& frame, const LocateOptions& options, LocateWorkspace* workspace) {
  std::string why;
  if (!options.Validate(&why)) throw InputError(why);
  if (frame.empty()) throw InputError("Locate: empty frame");
  if (frame.channels() != 1)
    throw InputError(fmt::format("Locate: frame has {} channels; expected one (grey) channel", frame.channels()));
  if (!options.mask.empty() && options.mask.size() != frame.size())
    throw InputError(fmt::format("detect.mask is {}x{} px but the frame is {}x{} px", options.mask.cols, options.mask.rows, frame.cols,
                                 frame.rows));
  LocateWorkspace local;
  LocateWorkspace& ws = workspace ? *workspace : local;

  const double d = options.diameter_px, r = 0.5 * d;
  const bool back = options.look == Look::kBackLit;
  const double min_sep = options.min_separation_px > 0 ? options.min_separation_px : 0.6 * d;
  const double min_signal = options.min_signal > 0 ? options.min_signal : (back ? 0.3 : 0.1);
  const double margin = options.edge_margin_px >= 0 ? options.edge_margin_px : r;
  const double spot_sigma = options.spot_sigma_px > 0 ? options.spot_sigma_px : 0.12 * d;

  // 1. Normalise.
  ToFloat(frame, &ws.image);
  Envelope(ws.image, d, &ws.envelope);
  cv::divide(ws.image, ws.envelope, ws.normalised);
  if (back) {
    // Optical density D = -ln(I / B): beads ~ -ln(transmission), gaps ~ 0, and overlapping
    // blurred shadows add (see EdgeTable).
    cv::max(ws.normalised, 1e-3, ws.normalised);
    cv::log(ws.normalised, ws.normalised);
    ws.normalised *= -1.0;
  } else {
    cv::blur(ws.normalised, ws.scratch, cv::Size(Odd(2 * d), Odd(2 * d)), cv::Point(-1, -1), cv::BORDER_REFLECT);
    cv::subtract(ws.normalised, ws.scratch, ws.normalised);
  }

  // 2. Matched filter and local maxima.
  if (back) {
    // Two box passes of width ~0.43 d approximate a Gaussian of sigma ~ d/4 at O(1) cost per pixel.
    const int k = Odd(0.43 * d);
    cv::blur(ws.normalised, ws.filtered, cv::Size(k, k), cv::Point(-1, -1), cv::BORDER_REFLECT);
    cv::blur(ws.filtered, ws.filtered, cv::Size(k, k), cv::Point(-1, -1), cv::BORDER_REFLECT);
  } else {
    cv::GaussianBlur(ws.normalised, ws.filtered, cv::Size(0, 0), spot_sigma, spot_sigma, cv::BORDER_REFLECT);
  }
  const int half = std::max(1, static_cast<int>(std::lround(0.5 * min_sep)));
  const cv::Rect area = options.roi.area() > 0 ? (options.roi & cv::Rect(0, 0, frame.cols, frame.rows)) : cv::Rect(0, 0, frame.cols, frame.rows);
  struct Candidate {
    double x, y, signal;
  };
  std::vector<Candidate> candidates;
  const cv::Mat& f = ws.filtered;
  for (int y = std::max(area.y, 1); y < std::min(area.y + area.height, f.rows - 1); ++y) {
    const float* row = f.ptr<float>(y);
    const float* up = f.ptr<float>(y - 1);
    const float* down = f.ptr<float>(y + 1);
    for (int x = std::max(area.x, 1); x < std::min(area.x + area.width, f.cols - 1); ++x) {
      const float v = row[x];
      if (v < min_signal) continue;
      // Strict on earlier pixels, non-strict on later ones: one maximum per plateau.
      if (!(v > up[x - 1] && v > up[x] && v > up[x + 1] && v > row[x - 1] && v >= row[x + 1] && v >= down[x - 1] &&
            v >= down[x] && v >= down[x + 1]))
        continue;
      bool is_max = true;
      for (int yy = std::max(0, y - half); yy <= std::min(f.rows - 1, y + half) && is_max; ++yy) {
        const float* rr = f.ptr<float>(yy);
        for (int xx = std::max(0, x - half); xx <= std::min(f.cols - 1, x + half); ++xx) {
          const bool earlier = yy < y || (yy == y && xx < x);
          if (rr[xx] > v || (earlier && rr[xx] == v)) {
            is_max = false;
            break;
          }
        }
      }
      if (is_max) candidates.push_back({static_cast<double>(x), static_cast<double>(y), static_cast<double>(v)});
    }
  }

  // 3. Refinement.
  const std::size_t n = candidates.size();
  std::vector<float> patch;
  if (back) {
    const double s_e = options.edge_sigma_px;
    const double window = r + 2.0 * s_e;
    std::vector<double> amplitude(n);
    for (std::size_t i = 0; i < n; ++i) {
      // Plateau height: mean of N over the central disc of radius r/2.
      const int cx = static_cast<int>(candidates[i].x), cy = static_cast<int>(candidates[i].y);
      const int h = std::max(1, static_cast<int>(0.5 * r));
      double sum = 0.0;
      int count = 0;
      for (int y = std::max(0, cy - h); y <= std::min(frame.rows - 1, cy + h); ++y)
        for (int x = std::max(0, cx - h); x <= std::min(frame.cols - 1, cx + h); ++x)
          if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= h * h) {
            sum += ws.normalised.at<float>(y, x);
            ++count;
          }
      amplitude[i] = count > 0 ? sum / count : 0.0;
    }
    double typical = 0.0;  // median plateau optical density -> absorbed fraction a
    if (n > 0) {
      std::vector<double> sorted = amplitude;
      std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
      typical = std::max(0.0, sorted[n / 2]);
    }
    const EdgeTable edge(r, s_e, r + 4.0 * s_e + 1.0, 1.0 - std::exp(-typical));
    const int passes = options.deblend ? 2 : 1;
    for (int pass = 0; pass < passes; ++pass) {
      const bool use_model = options.deblend;
      if (use_model) {
        ws.model.create(frame.size(), CV_32F);
        ws.model.setTo(0.0f);
        for (std::size_t i = 0; i < n; ++i) Splat(ws.model, candidates[i].x, candidates[i].y, amplitude[i], edge, +1.0);
      }
      std::vector<Candidate> next = candidates;
      for (std::size_t i = 0; i < n; ++i) {
        OwnModel own;
        if (use_model) own = {&edge, candidates[i].x, candidates[i].y, amplitude[i]};
        double cx = candidates[i].x, cy = candidates[i].y;
        RefineCentroid(ws.normalised, use_model ? &ws.model : nullptr, own, window, r, options.refine_iterations, &patch, &cx, &cy);
        next[i].x = cx;
        next[i].y = cy;
      }
      candidates.swap(next);
    }
  } else {
    const double window = 2.5 * spot_sigma;
    for (std::size_t i = 0; i < n; ++i) {
      double cx = candidates[i].x, cy = candidates[i].y;
      RefineCentroid(ws.normalised, nullptr, OwnModel{}, window, r, options.refine_iterations, &patch, &cx, &cy);
      candidates[i].x = cx;
      candidates[i].y = cy;
    }
  }

  // Merge refined positions that converged onto one bead (keep the stronger), apply margins
  // and the mask.
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return candidates[a].signal > candidates[b].signal; });
  std::vector<char> keep(n, 1);
  {
    // Cell grid of size min_sep for the duplicate check.
    const double cell = min_sep;
    const int gw = static_cast<int>(frame.cols / cell) + 1, gh = static_cast<int>(frame.rows / cell) + 1;
    std::vector<std::vector<std::size_t>> grid(static_cast<std::size_t>(gw) * gh);
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = order[k];
      const double x = candidates[i].x, y = candidates[i].y;
      if (x < margin || y < margin || x > frame.cols - 1 - margin || y > frame.rows - 1 - margin ||
          (!options.mask.empty() && options.mask.at<std::uint8_t>(static_cast<int>(std::lround(y)), static_cast<int>(std::lround(x))) == 0) ||
          !area.contains(cv::Point(static_cast<int>(std::lround(x)), static_cast<int>(std::lround(y))))) {
        keep[i] = 0;
        continue;
      }
      const int gx = std::clamp(static_cast<int>(x / cell), 0, gw - 1), gy = std::clamp(static_cast<int>(y / cell), 0, gh - 1);
      for (int yy = std::max(0, gy - 1); yy <= std::min(gh - 1, gy + 1) && keep[i]; ++yy)
        for (int xx = std::max(0, gx - 1); xx <= std::min(gw - 1, gx + 1); ++xx)
          for (std::size_t j : grid[static_cast<std::size_t>(yy) * gw + xx])
            if (std::hypot(candidates[j].x - x, candidates[j].y - y) < min_sep) keep[i] = 0;
      if (keep[i]) grid[static_cast<std::size_t>(gy) * gw + gx].push_back(i);
    }
  }
  Detections out;
  out.Reserve(n);
  std::vector<double> signals;
  for (std::size_t i = 0; i < n; ++i)
    if (keep[i]) signals.push_back(candidates[i].signal);
  double median = 1.0;
  if (!signals.empty()) {
    std::nth_element(signals.begin(), signals.begin() + signals.size() / 2, signals.end());
    median = signals[signals.size() / 2];
  }
  for (std::size_t i = 0; i < n; ++i)
    if (keep[i]) out.Add(candidates[i].x, candidates[i].y, candidates[i].signal, std::min(1.0, candidates[i].signal / median));
  return out;
}

}  // namespace hopper::video
