// Bead detection: normalisation by the local brightness envelope, matched filtering, local
// maxima, then a least-squares fit of every back-lit bead with its neighbours modelled, or the
// centroid of the front-lit spot (see exp/video/locate.hpp for the method and the conventions).
#include "exp/video/locate.hpp"

#include <fmt/format.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <numeric>

#include "core/error.hpp"
#include "exp/video/populations.hpp"
#include "bead_model.hpp"
#include "fast_filters.hpp"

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
  if (fit_sweeps < 1 || fit_sweeps > 10) return fail(fmt::format("detect.fit_sweeps = {} violates 1 <= fit_sweeps <= 10", fit_sweeps));
  if (!(max_misfit >= 0.0 && max_misfit <= 10.0))
    return fail(fmt::format("detect.max_misfit = {} violates 0 <= max_misfit <= 10 (0: no cut)", max_misfit));
  if (!(misfit_factor >= 1.0 && misfit_factor <= 100.0))
    return fail(fmt::format("detect.misfit_factor = {} violates 1 <= misfit_factor <= 100", misfit_factor));
  if (!(min_visible > 0.0 && min_visible <= 1.0)) return fail(fmt::format("detect.min_visible = {} violates 0 < min_visible <= 1", min_visible));
  if (!mask.empty() && mask.type() != CV_8UC1) return fail("detect.mask must be an 8-bit single-channel image");
  for (std::size_t i = 0; i < populations.size(); ++i) {
    if (look != Look::kBackLit) return fail("populations need detect.look = \"backlit\"");
    if (!populations[i].Validate(why)) return false;
    for (std::size_t j = 0; j < i; ++j)
      if (populations[j].name == populations[i].name) return fail(fmt::format("two populations are named \"{}\"", populations[i].name));
  }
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
// interpolated back to full size (cheap and independent of the bead density). With
// floor_in_place, B = max(B, 1e-6) in its own matrix; without, `envelope` is a view into `scratch`
// and the caller applies the floor.
void Envelope(const cv::Mat& image, double diameter_px, bool floor_in_place, cv::Mat* envelope, cv::Mat* scratch) {
  const int b = std::max(2, static_cast<int>(std::lround(diameter_px)));
  const int bw = (image.cols + b - 1) / b, bh = (image.rows + b - 1) / b;
  cv::Mat blocks(bh, bw, CV_32F, cv::Scalar(0.0f));
  for (int y = 0; y < image.rows; ++y) {
    const float* row = image.ptr<float>(y);
    float* brow = blocks.ptr<float>(y / b);
    for (int bx = 0; bx < bw; ++bx) {
      const int x0 = bx * b, x1 = std::min(image.cols, x0 + b);
      float m = brow[bx];
#pragma omp simd reduction(max : m)
      for (int x = x0; x < x1; ++x) m = std::max(m, row[x]);
      brow[bx] = m;
    }
  }
  cv::dilate(blocks, blocks, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  cv::blur(blocks, blocks, cv::Size(3, 3), cv::Point(-1, -1), cv::BORDER_REPLICATE);
  // Upsampling by exactly b maps block k's value to pixel k b + (b - 1) / 2, the centre of the
  // block (OpenCV: src = (dst + 0.5) / b - 0.5); the frame is the top-left part of the result.
  // Resizing to the frame size instead would stretch the blocks by bw b / cols (up to a block
  // off at the far border), which tilts B across isolated beads.
  cv::resize(blocks, *scratch, cv::Size(bw * b, bh * b), 0, 0, cv::INTER_LINEAR);
  if (!floor_in_place) {  // a view: the back-lit normalisation applies the floor 1e-6 itself
    *envelope = (*scratch)(cv::Rect(0, 0, image.cols, image.rows));
    return;
  }
  if (envelope->datastart == scratch->datastart) envelope->release();  // was a view (back-lit frame)
  (*scratch)(cv::Rect(0, 0, image.cols, image.rows)).copyTo(*envelope);
  cv::max(*envelope, 1e-6, *envelope);
}

// Iterative centroid of `values` in a disc window of radius w, with fractional weights at the rim
// and the mean over the ring [w + 0.5, w + 1.5) as baseline; iterations stop when a step is below
// 1e-3 px, or keep the last estimate when the window would move more than min(r, 2 px) from the
// start. Used for the front-lit spots and, with `deblend` off, for back-lit beads.
void RefineCentroid(const cv::Mat& values, double w, double r, int iterations, double* cx, double* cy) {
  constexpr double kMaxShift = 2.0;
  const double reach = w + 1.5 + kMaxShift;
  const double sx = *cx, sy = *cy;
  const int x0 = std::max(0, static_cast<int>(std::floor(sx - reach)));
  const int x1 = std::min(values.cols - 1, static_cast<int>(std::ceil(sx + reach)));
  const int y0 = std::max(0, static_cast<int>(std::floor(sy - reach)));
  const int y1 = std::min(values.rows - 1, static_cast<int>(std::ceil(sy + reach)));
  const double inner2 = (w - 0.5) * (w - 0.5), outer2 = (w + 1.5) * (w + 1.5);
  double x = sx, y = sy;
  for (int it = 0; it < iterations; ++it) {
    double ring_sum = 0.0, ring_n = 0.0, m = 0.0, mx = 0.0, my = 0.0, area = 0.0, ax = 0.0, ay = 0.0;
    const int wy0 = std::max(y0, static_cast<int>(std::floor(y - w - 1.5))), wy1 = std::min(y1, static_cast<int>(std::ceil(y + w + 1.5)));
    const int wx0 = std::max(x0, static_cast<int>(std::floor(x - w - 1.5))), wx1 = std::min(x1, static_cast<int>(std::ceil(x + w + 1.5)));
    for (int yy = wy0; yy <= wy1; ++yy) {
      const float* row = values.ptr<float>(yy);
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
          ax += cover * dx;
          ay += cover * dy;
        }
      }
    }
    // Baseline removal: sum cover (v - b) (x - c) = mx - b ax. The window's own first moment
    // (ax, ay) vanishes for a continuous disc but not for its pixel sampling off the pixel grid
    // (up to ~0.3 px^2 here); left in, it pulls the centroid by b ax / mass toward the grid
    // (0.01-0.02 px for front-lit spots on their disc, b ~ 1/3 of the spot height).
    const double base = ring_n > 0 ? ring_sum / ring_n : 0.0;
    const double mass = m - base * area;
    if (!(mass > 1e-9)) break;
    const double nx = x + (mx - base * ax) / mass, ny = y + (my - base * ay) / mass;
    if (!std::isfinite(nx) || !std::isfinite(ny) || std::hypot(nx - sx, ny - sy) > std::min(r, kMaxShift)) break;
    const double step = std::hypot(nx - x, ny - y);
    x = nx;
    y = ny;
    if (step < 1e-3) break;
  }
  *cx = x;
  *cy = y;
}


// Single-bead optical-density profile P(q), q = rho^2 the squared distance to the centre,
// normalised to 1 on the plateau. With the edge e(rho) = 0.5 erfc((rho - r) / (sqrt(2) s)) and a
// bead absorbing the fraction a of the light, the optical density of one bead is -ln(1 - a e), so
// P = -ln(1 - a e) / -ln(1 - a) (a = 0: e itself). Optical densities of overlapping shadows add
// (Beer-Lambert): a sum of such profiles models a dense packing where the shadows meet.
// P is taken as exactly 1 inside rho_in = r - 3 s (1 - P < 0.005 there for a = 0.85) and 0
// beyond rho_out = r + 2.5 s (P < 0.003; wider bounds change no position by more than 0.001 px
// on the test packings); only the annulus in between is tabulated, in steps of 1/32 px^2
// of q (< 0.003 px of rho at the edge of a bead of d >= 12 px). InAnnulus() interpolates
// linearly and returns the slope dP/dq of that interpolant, so model and derivative agree.
struct Profile {
  static constexpr float kInvStep = 32.0f;
  Profile(double r, double s, double a) {
    const double rho_in = std::max(0.0, r - 3.0 * s), rho_out = r + 2.5 * s;
    inner2 = static_cast<float>(rho_in * rho_in);
    outer2 = static_cast<float>(rho_out * rho_out);
    outer = rho_out;
    absorbed = a;
    const int n = static_cast<int>((outer2 - inner2) * kInvStep) + 2;
    values.resize(n + 1);
    const double od = a > 1e-6 ? -std::log(1.0 - a) : 1.0;
    for (int i = 0; i <= n; ++i) {
      const double rho = std::sqrt(inner2 + i / kInvStep);
      const double e = rho >= rho_out ? 0.0 : 0.5 * std::erfc((rho - r) / (std::sqrt(2.0) * s));
      values[i] = static_cast<float>(a > 1e-6 ? -std::log(1.0 - a * e) / od : e);
    }
    values[0] = 1.0f;  // continuous with the plateau
  }
  // P(q) and dP/dq for inner2 <= q < outer2 (callers handle the plateau and the outside).
  void InAnnulus(float q, float* value, float* slope) const {
    const float u = (q - inner2) * kInvStep;
    const int i = static_cast<int>(u);
    const float dv = values[i + 1] - values[i];
    *value = values[i] + (u - i) * dv;
    *slope = dv * kInvStep;
  }
  float Value(float q) const {
    if (q <= inner2) return 1.0f;
    if (q >= outer2) return 0.0f;
    float v, slope;
    InAnnulus(q, &v, &slope);
    return v;
  }
  float inner2 = 0.0f, outer2 = 0.0f;
  double outer = 0.0;
  double absorbed = 0.0;  // a
  std::vector<float> values;
};

// The profile's table as plain values for the pixel loops (the compiler cannot keep members of
// a referenced object in registers across stores to the image).
struct ProfileView {
  explicit ProfileView(const Profile& p) : table(p.values.data()), inner2(p.inner2), outer2(p.outer2) {}
  // P(q) for any q.
  float Value(float q) const {
    const float u = (std::clamp(q, inner2, outer2) - inner2) * Profile::kInvStep;
    const int i = static_cast<int>(u);
    return table[i] + (u - i) * (table[i + 1] - table[i]);
  }
  const float* table;
  float inner2, outer2;
};

// floor / ceil to int without a library call (the default x86-64 target has no SSE4.1 rounding).
inline int FloorInt(double v) {
  const int i = static_cast<int>(v);
  return i - (v < i);
}
inline int CeilInt(double v) {
  const int i = static_cast<int>(v);
  return i + (v > i);
}

// Pixel range [x0, x1] of row y inside the disc of squared radius rad2 around (cx, cy), clipped to
// [0, cols - 1]; empty (x1 < x0) when the row misses the disc.
inline void DiscRow(double cx, double cy, double rad2, int y, int cols, int* x0, int* x1) {
  const double dy = y - cy;
  const double h2 = rad2 - dy * dy;
  if (h2 < 0.0) {
    *x0 = 1;
    *x1 = 0;
    return;
  }
  const double h = std::sqrt(h2);
  *x0 = std::max(0, CeilInt(cx - h));
  *x1 = std::min(cols - 1, FloorInt(cx + h));
}

// Row y of a disc of squared radius rad2 split at the plateau: pixels [x0, x1] in the disc, of
// which [p0, p1] (possibly empty) have q <= inner2.
struct RowSplit {
  int x0, x1, p0, p1;
};
inline RowSplit SplitRow(double cx, double cy, double rad2, const Profile& profile, int y, int cols) {
  RowSplit s;
  DiscRow(cx, cy, rad2, y, cols, &s.x0, &s.x1);
  DiscRow(cx, cy, std::min(rad2, static_cast<double>(profile.inner2)), y, cols, &s.p0, &s.p1);
  if (s.p1 < s.p0) {  // no plateau on this row: an empty run after the disc
    s.p0 = s.x1 + 1;
    s.p1 = s.x1;
  }
  return s;
}

struct Bead {
  double x, y, amplitude;
};

// model += amplitude * P(|p - c|^2) (amplitude < 0 removes a bead).
void Splat(cv::Mat& model, double cx, double cy, double amplitude, const Profile& profile) {
  const ProfileView view(profile);
  const float a = static_cast<float>(amplitude);
  const int y0 = std::max(0, CeilInt(cy - profile.outer)), y1 = std::min(model.rows - 1, FloorInt(cy + profile.outer));
  for (int y = y0; y <= y1; ++y) {
    const RowSplit s = SplitRow(cx, cy, profile.outer2, profile, y, model.cols);
    float* row = model.ptr<float>(y);
    const float dy = static_cast<float>(y - cy), dy2 = dy * dy;
    const float fx0 = static_cast<float>(s.x0 - cx);
    const int left_end = std::min(s.x1, s.p0 - 1), right_start = std::max(s.x0, s.p1 + 1);
#pragma omp simd
    for (int x = s.x0; x <= left_end; ++x) {
      const float dx = fx0 + static_cast<float>(x - s.x0);
      row[x] += a * view.Value(dx * dx + dy2);
    }
    for (int x = s.p0; x <= s.p1; ++x) row[x] += a;
#pragma omp simd
    for (int x = right_start; x <= s.x1; ++x) {
      const float dx = fx0 + static_cast<float>(x - s.x0);
      row[x] += a * view.Value(dx * dx + dy2);
    }
  }
}

// Steps up to this size update the model linearly (FitStep); larger ones redraw the bead.
constexpr double kLinearUpdatePx = 0.25;

// The pixels of one bead's fit window, gathered: on the edge annulus P, the Jacobian of the
// position (d(model)/dc_x = -2 A dP/dq (x - c_x), likewise y) and the residual N - model, in
// four arrays of `buffer`; the plateau runs (P = 1) only summed. `segments` locates both in the
// image for the linear model update.
struct FitScratch {
  struct Segment {
    int y, x0, x1;
    std::size_t offset;  // into the gathered arrays; kPlateau for a plateau run
  };
  static constexpr std::size_t kPlateau = ~std::size_t{0};
  std::vector<float> buffer;
  std::vector<Segment> segments;
  float *pv = nullptr, *jxv = nullptr, *jyv = nullptr, *rv = nullptr;  // P, J_x, J_y, residual
  std::size_t m = 0;                                                    // annulus pixels gathered
  int plateau_n = 0;                                                    // plateau pixels
  float plateau_res = 0.0f, plateau_ss = 0.0f;                          // their sum of r and r^2
};

// Gathers the window |p - c| < window of the bead at (cx, cy) with amplitude a into *scratch.
void GatherFitWindow(const cv::Mat& values, const cv::Mat& model, const Profile& profile, double window, double cx, double cy, double a,
                     FitScratch* scratch) {
  const ProfileView view(profile);
  const double w2 = window * window;
  const float fa = static_cast<float>(a);
  const int span = 2 * static_cast<int>(window) + 3;
  const std::size_t capacity = static_cast<std::size_t>(span) * span;
  scratch->buffer.resize(4 * capacity);
  scratch->segments.clear();
  float* const pv = scratch->pv = scratch->buffer.data();  // P
  float* const jxv = scratch->jxv = pv + capacity;         // d(model)/dc_x = -2 A dP/dq (x - c_x)
  float* const jyv = scratch->jyv = jxv + capacity;        // d(model)/dc_y
  float* const rv = scratch->rv = jyv + capacity;          // residual N - model
  // Gather the annulus pixels of the window (look-ups, scalar); sum the plateau residuals.
  std::size_t m = 0;
  int plateau_n = 0;
  float plateau_res = 0.0f, plateau_ss = 0.0f;
  const float* table = view.table;
  const float inner2 = view.inner2, outer2 = view.outer2, k = -2.0f * Profile::kInvStep * fa;
  const int y0 = std::max(0, CeilInt(cy - window)), y1 = std::min(values.rows - 1, FloorInt(cy + window));
  for (int y = y0; y <= y1; ++y) {
    const RowSplit s = SplitRow(cx, cy, w2, profile, y, values.cols);
    if (s.x1 < s.x0) continue;
    const float* nrow = values.ptr<float>(y);
    const float* mrow = model.ptr<float>(y);
    const float dy = static_cast<float>(y - cy), dy2 = dy * dy;
    const float fx0 = static_cast<float>(s.x0 - cx);
    auto gather = [&](int from, int to) {
#pragma omp simd
      for (int x = from; x <= to; ++x) {
        const float dx = fx0 + static_cast<float>(x - s.x0);
        const float u = (std::clamp(dx * dx + dy2, inner2, outer2) - inner2) * Profile::kInvStep;
        const int i = static_cast<int>(u);
        const float dp = table[i + 1] - table[i];
        const std::size_t j = m + static_cast<std::size_t>(x - from);
        pv[j] = table[i] + (u - static_cast<float>(i)) * dp;
        jxv[j] = k * dp * dx;
        jyv[j] = k * dp * dy;
        rv[j] = nrow[x] - mrow[x];
      }
      if (to >= from) scratch->segments.push_back({y, from, to, m});
      m += static_cast<std::size_t>(std::max(0, to - from + 1));
    };
    gather(s.x0, std::min(s.x1, s.p0 - 1));
    gather(std::max(s.x0, s.p1 + 1), s.x1);
    for (int x = s.p0; x <= s.p1; ++x) {
      const float res = nrow[x] - mrow[x];
      plateau_res += res;
      plateau_ss += res * res;
    }
    plateau_n += std::max(0, s.p1 - s.p0 + 1);
    if (s.p1 >= s.p0) scratch->segments.push_back({y, s.p0, s.p1, FitScratch::kPlateau});
  }
  scratch->m = m;
  scratch->plateau_n = plateau_n;
  scratch->plateau_res = plateau_res;
  scratch->plateau_ss = plateau_ss;
}

// The normal equations of (x, y, A, b) over the gathered window: h the upper triangle (xx, xy, xA,
// xb, yy, yA, yb, AA, Ab, bb), g the gradient; *model_p2 = sum P^2, *ss0 = sum r^2.
void FitNormalEquations(const FitScratch& scratch, double h[10], double g[4], double* model_p2, double* ss0) {
  const float *pv = scratch.pv, *jxv = scratch.jxv, *jyv = scratch.jyv, *rv = scratch.rv;
  const std::size_t m = scratch.m;
  const int plateau_n = scratch.plateau_n;
  float sxx = 0, sxy = 0, syy = 0, sxa = 0, sya = 0, sxb = 0, syb = 0, saa = 0, sab = 0;
  float gx = 0, gy = 0, ga = 0, gb = 0, srr = 0;
#pragma omp simd reduction(+ : sxx, sxy, syy, sxa, sya, sxb, syb, saa, sab, gx, gy, ga, gb, srr)
  for (std::size_t j = 0; j < m; ++j) {
    const float jx = jxv[j], jy = jyv[j], p = pv[j], res = rv[j];
    sxx += jx * jx;
    sxy += jx * jy;
    syy += jy * jy;
    sxa += jx * p;
    sya += jy * p;
    sxb += jx;
    syb += jy;
    saa += p * p;
    sab += p;
    gx += jx * res;
    gy += jy * res;
    ga += p * res;
    gb += res;
    srr += res * res;
  }
  const double hs[10] = {sxx, sxy, sxa, sxb, syy, sya, syb, static_cast<double>(saa) + plateau_n, static_cast<double>(sab) + plateau_n,
                         static_cast<double>(m) + plateau_n};
  const double gs[4] = {gx, gy, static_cast<double>(ga) + scratch.plateau_res, static_cast<double>(gb) + scratch.plateau_res};
  std::copy(hs, hs + 10, h);
  std::copy(gs, gs + 4, g);
  *model_p2 = static_cast<double>(saa) + plateau_n;
  *ss0 = static_cast<double>(srr) + scratch.plateau_ss;
}

// A small step: the model changes by J delta to first order over the gathered window; the error
// is even about the centre (second order), hence orthogonal to the position derivatives of this bead.
void UpdateModelLinearly(const FitScratch& scratch, const Bead& old, const Bead& bead, cv::Mat& model) {
  const float ddx = static_cast<float>(bead.x - old.x), ddy = static_cast<float>(bead.y - old.y);
  const float dda = static_cast<float>(bead.amplitude - old.amplitude);
  for (const FitScratch::Segment& seg : scratch.segments) {
    float* row = model.ptr<float>(seg.y) + seg.x0;
    const int len = seg.x1 - seg.x0 + 1;
    if (seg.offset == FitScratch::kPlateau) {
      for (int k2 = 0; k2 < len; ++k2) row[k2] += dda;
      continue;
    }
    const float* p = scratch.pv + seg.offset;
    const float* jx = scratch.jxv + seg.offset;
    const float* jy = scratch.jyv + seg.offset;
#pragma omp simd
    for (int k2 = 0; k2 < len; ++k2) row[k2] += dda * p[k2] + ddx * jx[k2] + ddy * jy[k2];
  }
}

// One Gauss-Newton step of the least-squares fit of `bead` with all its neighbours modelled.
// `model` holds the sum of every bead's model (this one included, at its current parameters), so
// the residual N - model - b vanishes at the solution of
//   N(p) = sum_j A_j P(|p - c_j|^2) + b    for |p - c| < window,
// b a local baseline (what the brightness envelope got wrong). Unknowns (c_x, c_y, A, b);
// d/dc_x A P(|p - c|^2) = -2 A dP/dq (x - c_x), no square root. Pixels on the plateau (P = 1,
// no position information) are summed without look-ups. The position step is capped at 1 px.
// Returns false when the normal equations are singular (the bead is left unchanged).
bool FitStep(const cv::Mat& values, cv::Mat& model, const Profile& profile, double window, const cv::Point2d& origin, double max_move,
             bool update_model, FitScratch* scratch, Bead* bead, double* misfit) {
  const double cx = bead->x, cy = bead->y;
  GatherFitWindow(values, model, profile, window, cx, cy, bead->amplitude, scratch);
  double h[10], g[4], model_p2, ss0;
  FitNormalEquations(*scratch, h, g, &model_p2, &ss0);
  // Goodness of fit: the residual sum of squares after a step c delta is, with H delta = g,
  // sum r^2 - (2 c - c^2) delta.g (no second pass over the pixels); relative to the energy of the
  // bead's model A^2 sum P^2.
  auto report = [&](double ss, double amplitude) {
    if (misfit) *misfit = std::max(0.0, ss) / std::max(1e-12, amplitude * amplitude * model_p2);
  };
  report(ss0, bead->amplitude);
  const double a[4][4] = {{h[0], h[1], h[2], h[3]}, {h[1], h[4], h[5], h[6]}, {h[2], h[5], h[7], h[8]}, {h[3], h[6], h[8], h[9]}};
  double delta[4];
  if (!detail::CholeskySolve4(a, g, delta)) {
    if (misfit) *misfit = std::numeric_limits<double>::infinity();
    return false;
  }
  const double step = std::hypot(delta[0], delta[1]);
  if (!std::isfinite(step) || !std::isfinite(delta[2])) return false;
  const double cap = step > 1.0 ? 1.0 / step : 1.0;
  if (std::hypot(cx + cap * delta[0] - origin.x, cy + cap * delta[1] - origin.y) > max_move) return false;
  const Bead old = *bead;
  bead->x = cx + cap * delta[0];
  bead->y = cy + cap * delta[1];
  bead->amplitude = std::max(0.0, bead->amplitude + cap * delta[2]);
  report(ss0 - (2.0 * cap - cap * cap) * (delta[0] * g[0] + delta[1] * g[1] + delta[2] * g[2] + delta[3] * g[3]), bead->amplitude);
  if (!update_model) return true;
  if (cap * step > kLinearUpdatePx || window < profile.outer - 1e-9) {
    Splat(model, old.x, old.y, -old.amplitude, profile);
    Splat(model, bead->x, bead->y, bead->amplitude, profile);
    return true;
  }
  UpdateModelLinearly(*scratch, old, *bead, model);
  return true;
}

// Rejection of what the bead model does not fit, in rounds: the beads whose misfit exceeds
// max_misfit are taken out of the model and the beads within two supports of them refitted (one
// Gauss-Newton step, the misfit recomputed). A chain of false beads along a dark band explains
// part of the band between its members, so taking out the worst raises the misfit of the others
// (an initially poor fit, see below);
// the rounds stop when no more bead is rejected (at most kRounds). A clean frame costs one pass
// over the misfits.
// The cut is max_misfit, raised in noisy or blurred frames to misfit_factor times the frame's
// median misfit (at most 5 max_misfit, so that a frame of mostly false candidates keeps a cut),
// and doubled for beads whose support comes within 1 px of the frame border: the beads beyond the
// border that are too little visible to be detected are not modelled, and their visible caps
// leave up to ~0.15 of unexplained energy in the neighbours' windows (measured on the chain flow).
// Returns the rejected beads (1).
std::vector<char> RejectMisfits(const cv::Mat& values, cv::Mat& model, const Profile& profile, const std::vector<cv::Point2d>& starts,
                                double max_move, double max_misfit, double misfit_factor, std::vector<Bead>* beads,
                                std::vector<double>* misfit, std::vector<double>* cuts_out) {
  constexpr int kRounds = 6;
  const std::size_t n = beads->size();
  std::vector<double> finite;
  finite.reserve(n);
  for (const double m : *misfit)
    if (std::isfinite(m)) finite.push_back(m);
  double cut = max_misfit;
  if (!finite.empty()) {
    std::nth_element(finite.begin(), finite.begin() + finite.size() / 2, finite.end());
    cut = std::max(max_misfit, std::min(misfit_factor * finite[finite.size() / 2], 5.0 * max_misfit));
  }
  const double near = profile.outer + 1.0;
  std::vector<double> cuts(n, cut);
  for (std::size_t i = 0; i < n; ++i) {
    const Bead& b = (*beads)[i];
    if (b.x < near || b.y < near || b.x > values.cols - 1 - near || b.y > values.rows - 1 - near) cuts[i] = 2.0 * cut;
  }
  // Only a bead that already fitted poorly in the first round (misfit above cut / 2) can be
  // rejected later: taking a false bead out of the model also raises the misfit of a true bead
  // touching it (by up to ~0.15 for touching beads), which must not start a cascade. (Next to
  // the border, where the cut is doubled, any bead can.)
  const std::vector<double> initial = *misfit;
  std::vector<char> removed(n, 0);
  std::vector<std::size_t> fresh;
  FitScratch scratch;
  const double reach2 = 4.0 * profile.outer * profile.outer;
  for (int round = 0; round < kRounds; ++round) {
    fresh.clear();
    for (std::size_t i = 0; i < n; ++i) {
      if (removed[i] || !((*misfit)[i] > cuts[i]) || (round > 0 && cuts[i] == cut && !(initial[i] > 0.5 * cut))) continue;
      removed[i] = 1;
      fresh.push_back(i);
      const Bead& b = (*beads)[i];
      Splat(model, b.x, b.y, -b.amplitude, profile);
    }
    if (fresh.empty() || round + 1 == kRounds) break;
    for (std::size_t i = 0; i < n; ++i) {
      if (removed[i]) continue;
      Bead b = (*beads)[i];
      bool close = false;
      for (const std::size_t j : fresh) {
        const double dx = b.x - (*beads)[j].x, dy = b.y - (*beads)[j].y;
        if (dx * dx + dy * dy < reach2) {
          close = true;
          break;
        }
      }
      if (close && FitStep(values, model, profile, profile.outer, starts[i], max_move, true, &scratch, &b, &(*misfit)[i])) (*beads)[i] = b;
    }
  }
  *cuts_out = std::move(cuts);
  return removed;
}

// Step 4b: dark straight bands across the beads (a scratch, a water line, a plate edge). A band
// crossing a bead adds its optical density to the bead's (transmissions multiply), so the bead's
// misfit exceeds the cut and it is rejected together with the false candidates of the band. The
// band is modelled beside the beads: in N,
//   B(p) = -ln(1 - a e(|u| - w / 2)),  a = 1 - exp(-D),  e(z) = 0.5 erfc(z / (sqrt(2) s)),
// u = (x - x_c) cos t + (y - y_c) sin t - rho the signed distance to the band's centre line, w its
// width, D its optical density (-ln transmission), s the edge blur of the beads. The line is found
// from the rejected candidates (the most collinear chain, RANSAC over pairs), then band and beads
// near it are fitted by alternation: the band by Levenberg-Marquardt on N minus the beads' model,
// the beads by their usual Gauss-Newton step on N minus the band; at the end the cut decides
// again on the beads near the band. The band itself yields no detection. Experimental
// (LocateOptions::model_dark_bands, off): it keeps 70-77 % of the crossed beads, but at 0.8 px RMS
// (docs/video.md, "Beads crossed by a dark line").
struct DarkBand {
  double rho = 0.0, theta = 0.0, width = 0.0, od = 0.0;  // [px], [rad], [px], optical density
  double xc = 0.0, yc = 0.0;                             // origin of rho [px]
  double Distance(double x, double y) const { return (x - xc) * std::cos(theta) + (y - yc) * std::sin(theta) - rho; }
};

// B at (x, y) and, with grad, its derivatives by (rho, theta, width, od).
double DarkBandValue(const DarkBand& b, double x, double y, double s_e, double* grad) {
  const double c = std::cos(b.theta), sn = std::sin(b.theta);
  const double u = (x - b.xc) * c + (y - b.yc) * sn - b.rho;
  const double z = std::abs(u) - 0.5 * b.width;
  const double a = 1.0 - std::exp(-b.od);
  const double e = 0.5 * std::erfc(z / (std::sqrt(2.0) * s_e));
  const double t = std::max(1e-9, 1.0 - a * e);
  if (grad) {
    const double de_dz = -std::exp(-0.5 * z * z / (s_e * s_e)) / (std::sqrt(2.0 * std::numbers::pi) * s_e);
    const double db_dz = a / t * de_dz;
    const double sgn = u >= 0.0 ? 1.0 : -1.0;
    grad[0] = -db_dz * sgn;
    grad[1] = db_dz * sgn * (-(x - b.xc) * sn + (y - b.yc) * c);
    grad[2] = -0.5 * db_dz;
    grad[3] = e * (1.0 - a) / t;
  }
  return -std::log(t);
}

// Pixel columns [*x0, *x1] of row y with |u| < reach (empty: *x1 < *x0).
void DarkBandRow(const DarkBand& b, double reach, int y, int cols, int* x0, int* x1) {
  const double c = std::cos(b.theta);
  const double u0 = b.Distance(0.0, y);
  *x0 = 1;
  *x1 = 0;
  if (std::abs(c) < 1e-9) {
    if (std::abs(u0) < reach) {
      *x0 = 0;
      *x1 = cols - 1;
    }
    return;
  }
  double lo = (-reach - u0) / c, hi = (reach - u0) / c;
  if (lo > hi) std::swap(lo, hi);
  *x0 = std::max(0, CeilInt(lo));
  *x1 = std::min(cols - 1, FloorInt(hi));
}

// The reach of a band's model: B < 1e-4 D beyond it.
double DarkBandReach(const DarkBand& b, double s_e) { return 0.5 * b.width + 4.0 * s_e; }

// Lines through chains of rejected candidates: the pair whose line has most points within
// 0.3 d (at least 5, spanning at least 4 d), refined by the principal axis of those points; its
// points are taken out and the search repeated (at most 4 bands).
std::vector<DarkBand> FindDarkBandLines(const std::vector<cv::Point2d>& points, double d, cv::Size size) {
  constexpr int kMinPoints = 5;
  constexpr int kMaxBands = 4;
  std::vector<DarkBand> bands;
  std::vector<char> used(points.size(), 0);
  const double tolerance = 0.15 * d;
  for (int k = 0; k < kMaxBands; ++k) {
    std::vector<std::size_t> best;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (used[i]) continue;
      for (std::size_t j = i + 1; j < points.size(); ++j) {
        if (used[j]) continue;
        const cv::Point2d dir = points[j] - points[i];
        const double len = std::hypot(dir.x, dir.y);
        if (len < 2.0 * d) continue;
        const double nx = -dir.y / len, ny = dir.x / len;
        std::vector<std::size_t> in;
        for (std::size_t m = 0; m < points.size(); ++m)
          if (!used[m] && std::abs((points[m].x - points[i].x) * nx + (points[m].y - points[i].y) * ny) < tolerance) in.push_back(m);
        if (in.size() > best.size()) best = std::move(in);
      }
    }
    if (best.size() < static_cast<std::size_t>(kMinPoints)) break;
    double mx = 0.0, my = 0.0;
    for (const std::size_t m : best) {
      mx += points[m].x;
      my += points[m].y;
    }
    mx /= best.size();
    my /= best.size();
    double sxx = 0.0, sxy = 0.0, syy = 0.0;
    for (const std::size_t m : best) {
      const double dx = points[m].x - mx, dy = points[m].y - my;
      sxx += dx * dx;
      sxy += dx * dy;
      syy += dy * dy;
    }
    const double along = 0.5 * std::atan2(2.0 * sxy, sxx - syy);  // direction of the principal axis
    double lo = 1e300, hi = -1e300;
    for (const std::size_t m : best) {
      const double t = (points[m].x - mx) * std::cos(along) + (points[m].y - my) * std::sin(along);
      lo = std::min(lo, t);
      hi = std::max(hi, t);
    }
    // Every point within d / 2 of the line belongs to it (the crossed beads beside the line).
    for (std::size_t m = 0; m < points.size(); ++m)
      if (std::abs((points[m].x - mx) * -std::sin(along) + (points[m].y - my) * std::cos(along)) < 0.5 * d) used[m] = 1;
    for (const std::size_t m : best) used[m] = 1;
    if (hi - lo < 4.0 * d) continue;
    DarkBand b;
    b.xc = 0.5 * (size.width - 1);
    b.yc = 0.5 * (size.height - 1);
    b.theta = along + 0.5 * std::numbers::pi;
    b.rho = (mx - b.xc) * std::cos(b.theta) + (my - b.yc) * std::sin(b.theta);
    b.width = 0.25 * d;
    b.od = 1.0;
    bands.push_back(b);
  }
  return bands;
}

// The band's start from the profile across its line: at each distance u (1 px bins, |u| < 1.5 d)
// the 20 % quantile of `target` along the line (the beads crossing it not yet modelled lie above);
// the centre at the highest bin within 0.3 d of the line, the width where the profile exceeds
// half of it, the optical density its height.
void StartDarkBand(const cv::Mat& target, double d, DarkBand* band) {
  const int half = static_cast<int>(std::ceil(1.5 * d));
  std::vector<std::vector<float>> bins(2 * half + 1);
  for (int y = 0; y < target.rows; ++y) {
    int x0, x1;
    DarkBandRow(*band, half, y, target.cols, &x0, &x1);
    const float* row = target.ptr<float>(y);
    for (int x = x0; x <= x1; ++x) {
      const int k = static_cast<int>(std::lround(band->Distance(x, y))) + half;
      if (k >= 0 && k <= 2 * half) bins[k].push_back(row[x]);
    }
  }
  std::vector<double> q(bins.size(), 0.0);
  for (std::size_t k = 0; k < bins.size(); ++k) {
    if (bins[k].empty()) continue;
    const std::size_t m = bins[k].size() / 5;
    std::nth_element(bins[k].begin(), bins[k].begin() + m, bins[k].end());
    q[k] = bins[k][m];
  }
  int centre = half;
  for (int k = half - static_cast<int>(0.3 * d); k <= half + static_cast<int>(0.3 * d); ++k)
    if (q[k] > q[centre]) centre = k;
  int lo = centre, hi = centre;
  while (lo > 0 && q[lo - 1] > 0.5 * q[centre]) --lo;
  while (hi < 2 * half && q[hi + 1] > 0.5 * q[centre]) ++hi;
  band->rho += 0.5 * (lo + hi) - half;
  band->width = std::max(1.0, static_cast<double>(hi - lo + 1));
  band->od = std::clamp(q[centre], 0.05, 7.0);
}

// Levenberg-Marquardt steps of one band on `target` (N minus everything else modelled) over the
// pixels within its reach (plus 2 px) at the start. Returns false when the band vanished or
// grew beyond 3 d.
bool FitDarkBand(const cv::Mat& target, const cv::Mat& beads_model, double s_e, double d, DarkBand* band) {
  constexpr int kSteps = 6;
  const double reach = DarkBandReach(*band, s_e) + 2.0;
  std::vector<cv::Point> pixels;
  for (int y = 0; y < target.rows; ++y) {
    int x0, x1;
    DarkBandRow(*band, reach, y, target.cols, &x0, &x1);
    for (int x = x0; x <= x1; ++x) pixels.emplace_back(x, y);
  }
  if (pixels.size() < 20) return false;
  // Weights exp(-2 N_beads): N = -ln(I / B) has a variance ~ 1 / I^2, large where the band
  // crosses a bead (a few grey levels pass both); the band's own part is left out of the weight,
  // which would otherwise favour a darker band.
  // Pixels more than kOutlier above the band are left out: beads not (yet) modelled.
  constexpr double kOutlier = 0.6;
  std::vector<double> weight(pixels.size());
  for (std::size_t i = 0; i < pixels.size(); ++i) {
    const cv::Point& p = pixels[i];
    const bool outlier = target.at<float>(p) - DarkBandValue(*band, p.x, p.y, s_e, nullptr) > kOutlier;
    weight[i] = outlier ? 0.0 : std::exp(-2.0 * (beads_model.at<float>(p) + DarkBandValue(*band, p.x, p.y, s_e, nullptr)));
  }
  auto sum_squares = [&](const DarkBand& b) {
    double ss = 0.0;
    for (std::size_t i = 0; i < pixels.size(); ++i) {
      const cv::Point& p = pixels[i];
      const double r = target.at<float>(p) - DarkBandValue(b, p.x, p.y, s_e, nullptr);
      ss += weight[i] * r * r;
    }
    return ss;
  };
  double lambda = 1e-3, ss = sum_squares(*band);
  for (int step = 0; step < kSteps; ++step) {
    double h[4][4] = {}, g[4] = {};
    for (std::size_t i = 0; i < pixels.size(); ++i) {
      const cv::Point& p = pixels[i];
      double j[4];
      const double r = target.at<float>(p) - DarkBandValue(*band, p.x, p.y, s_e, j);
      for (int a = 0; a < 4; ++a) {
        g[a] += weight[i] * j[a] * r;
        for (int b = 0; b <= a; ++b) h[a][b] += weight[i] * j[a] * j[b];
      }
    }
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b) h[a][b] = h[b][a];
    bool improved = false;
    for (int attempt = 0; attempt < 6 && !improved; ++attempt) {
      double damped[4][4], delta[4];
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) damped[a][b] = h[a][b] + (a == b ? lambda * h[a][a] + 1e-9 : 0.0);
      if (!detail::CholeskySolve4(damped, g, delta)) {
        lambda *= 10.0;
        continue;
      }
      DarkBand trial = *band;
      trial.rho += std::clamp(delta[0], -1.0, 1.0);
      trial.theta += std::clamp(delta[1], -0.02, 0.02);
      trial.width = std::max(0.3, trial.width + std::clamp(delta[2], -1.0, 1.0));
      trial.od = std::clamp(trial.od + delta[3], 0.0, 7.0);
      const double ss_trial = sum_squares(trial);
      if (ss_trial < ss) {
        *band = trial;
        ss = ss_trial;
        lambda = std::max(1e-6, 0.3 * lambda);
        improved = true;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) break;
  }
  return band->od > 0.05 && band->width < 3.0 * d;
}

// Adds scale * B of the band to `image` within its reach.
void DrawDarkBand(const DarkBand& band, double s_e, double scale, cv::Mat& image) {
  const double reach = DarkBandReach(band, s_e);
  for (int y = 0; y < image.rows; ++y) {
    int x0, x1;
    DarkBandRow(band, reach, y, image.cols, &x0, &x1);
    float* row = image.ptr<float>(y);
    for (int x = x0; x <= x1; ++x) row[x] += static_cast<float>(scale * DarkBandValue(band, x, y, s_e, nullptr));
  }
}

// Step 4b (see DarkBand): with at least 5 rejected candidates, the bands through them fitted
// together with the beads near them; the rejected beads that then fit (misfit below their cut)
// are kept, the others stay rejected. `values` is N, `model` the sum of the kept beads' models
// (updated). Frames without such a chain cost one count of the rejected.
void ModelDarkBands(const cv::Mat& values, cv::Mat& model, const Profile& profile, const std::vector<cv::Point2d>& starts, double r,
                    double s_e, const std::vector<double>& cuts, std::vector<Bead>* beads, std::vector<double>* misfit,
                    std::vector<char>* removed) {
  constexpr int kAlternations = 6;
  if (removed->empty()) return;
  std::vector<cv::Point2d> points;
  for (std::size_t i = 0; i < removed->size(); ++i)
    if ((*removed)[i]) points.push_back(starts[i]);
  if (points.size() < 5) return;
  std::vector<DarkBand> bands = FindDarkBandLines(points, 2.0 * r, values.size());
  if (bands.empty()) return;
  // The beads whose support may meet a band (its width is not known yet: up to 2 d).
  const std::size_t n = beads->size();
  std::vector<std::size_t> near;
  for (std::size_t i = 0; i < n; ++i)
    for (const DarkBand& b : bands)
      if (std::abs(b.Distance((*beads)[i].x, (*beads)[i].y)) < 2.0 * r + profile.outer) {
        near.push_back(i);
        break;
      }
  // Alternation: the bands on N minus the beads and the other bands (the first time from their
  // profile, with the crossed beads still rejected, not modelled); then the beads near them on N
  // minus the bands, the rejected ones included; a rejected bead that fits (misfit below its cut)
  // comes back into the model, and at the end every bead near a band is judged by the cut again.
  cv::Mat band_image(values.size(), CV_32F, cv::Scalar(0.0f)), target, bead_values, judge_values;
  FitScratch scratch;
  std::vector<char> fitted(bands.size(), 1);
  std::vector<char> trial = *removed;
  const double plateau = -std::log(1.0 - profile.absorbed);  // the typical bead's optical density
  for (int round = 0; round < kAlternations; ++round) {
    for (std::size_t k = 0; k < bands.size(); ++k) {
      if (!fitted[k]) continue;
      if (round > 0) DrawDarkBand(bands[k], s_e, -1.0, band_image);  // drawn in the round before
      cv::subtract(values, model, target);
      cv::subtract(target, band_image, target);
      if (round == 0) StartDarkBand(target, 2.0 * r, &bands[k]);
      fitted[k] = FitDarkBand(target, model, s_e, 2.0 * r, &bands[k]);
      if (fitted[k]) DrawDarkBand(bands[k], s_e, 1.0, band_image);
    }
    // The beads are fitted on N minus the bands.
    cv::subtract(values, band_image, bead_values);
    const bool last = round + 1 == kAlternations;
    // One Gauss-Newton step of bead i, redrawn in the model (the linear update of FitStep holds
    // for small steps only, and these may change the amplitude by all of it).
    auto refit = [&](std::size_t i) {
      Bead b = (*beads)[i];
      if (!FitStep(bead_values, model, profile, profile.outer, starts[i], r, false, &scratch, &b, &(*misfit)[i])) return;
      Splat(model, (*beads)[i].x, (*beads)[i].y, -(*beads)[i].amplitude, profile);
      Splat(model, b.x, b.y, b.amplitude, profile);
      (*beads)[i] = b;
    };
    // The judgement of a bead under a band: its misfit on the pixels where the band is lighter
    // than 0.3 (those under it set to the model: no residual). There the light is the product of
    // two small transmissions, a few grey levels, and N noisy and biased (its variance grows as
    // 1 / I^2, a pixel at 0 grey levels is clamped to N ~ 7): they would reject every bead.
    bead_values.copyTo(judge_values);
    auto judged_misfit = [&](std::size_t i) {
      Bead b = (*beads)[i];
      const int reach = static_cast<int>(std::ceil(profile.outer)) + 1;
      const cv::Rect box = cv::Rect(static_cast<int>(b.x) - reach, static_cast<int>(b.y) - reach, 2 * reach + 1, 2 * reach + 1) &
                           cv::Rect(0, 0, values.cols, values.rows);
      model(box).copyTo(judge_values(box), band_image(box) > 0.3f);
      double m = std::numeric_limits<double>::infinity();
      FitStep(judge_values, model, profile, profile.outer, starts[i], r, false, &scratch, &b, &m);
      return m;
    };
    for (const std::size_t i : near) {
      const Bead b = (*beads)[i];
      if (trial[i]) {  // a rejected bead: two steps against the model of the others
        if (round > 0 && !last) continue;
        Splat(model, b.x, b.y, b.amplitude, profile);
        for (int step = 0; step < 2; ++step) refit(i);
        if (judged_misfit(i) > cuts[i] || (*beads)[i].amplitude < 0.5 * plateau) {
          Splat(model, (*beads)[i].x, (*beads)[i].y, -(*beads)[i].amplitude, profile);
        } else {
          trial[i] = 0;
        }
        continue;
      }
      refit(i);
      if (last && (*removed)[i] && judged_misfit(i) > cuts[i]) {
        trial[i] = 1;
        Splat(model, (*beads)[i].x, (*beads)[i].y, -(*beads)[i].amplitude, profile);
      }
    }
  }
  *removed = trial;
}

// A border pixel of the matched filter is a peak when it is higher than its neighbours inside the
// frame (strictly than the earlier ones, at least as high as the later ones).
bool IsBorderPeak(const cv::Mat& f, int x, int y) {
  const float v = f.at<float>(y, x);
  for (int yy = std::max(0, y - 1); yy <= std::min(f.rows - 1, y + 1); ++yy)
    for (int xx = std::max(0, x - 1); xx <= std::min(f.cols - 1, x + 1); ++xx) {
      const bool earlier = yy < y || (yy == y && xx < x);
      const float w = f.at<float>(yy, xx);
      if ((yy != y || xx != x) && (w > v || (earlier && w == v))) return false;
    }
  return true;
}

// (x, y) is the maximum of its (2 half + 1)^2 window of f (one maximum per plateau: strict on
// earlier pixels, non-strict on later ones).
bool IsWindowMaximum(const cv::Mat& f, int x, int y, int half) {
  const float v = f.at<float>(y, x);
  for (int yy = std::max(0, y - half); yy <= std::min(f.rows - 1, y + half); ++yy) {
    const float* rr = f.ptr<float>(yy);
    for (int xx = std::max(0, x - half); xx <= std::min(f.cols - 1, x + half); ++xx) {
      const bool earlier = yy < y || (yy == y && xx < x);
      if (rr[xx] > v || (earlier && rr[xx] == v)) return false;
    }
  }
  return true;
}

// A refined candidate before the final selection.
struct Selected {
  double x, y, signal, misfit;
};

// The final selection: candidates the bead model does not fit (misfit above the cut) are
// rejected and counted; then refined positions that converged onto one bead are merged (the
// stronger kept), margins, the part of a partial bead inside the frame, the ROI and the mask
// applied (the ROI and mask at the nearest frame pixel of a centre outside the frame).
Detections SelectBeads(const std::vector<Selected>& c, cv::Size size, const cv::Rect& area, const LocateOptions& options, double min_sep,
                       double margin, bool partial_beads, const std::vector<char>& misfit_rejected) {
  const std::size_t n = c.size();
  const double r = 0.5 * options.diameter_px;
  Detections out;
  out.Reserve(n);
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return c[a].signal > c[b].signal; });
  std::vector<char> keep(n, 1), partial(n, 0);
  // Cell grid of size min_sep for the duplicate check.
  const double cell = min_sep;
  const int gw = static_cast<int>(size.width / cell) + 1, gh = static_cast<int>(size.height / cell) + 1;
  std::vector<std::vector<std::size_t>> grid(static_cast<std::size_t>(gw) * gh);
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = order[k];
    const double x = c[i].x, y = c[i].y;
    const cv::Point nearest(std::clamp(static_cast<int>(std::lround(x)), 0, size.width - 1),
                            std::clamp(static_cast<int>(std::lround(y)), 0, size.height - 1));
    if (x < margin || y < margin || x > size.width - 1 - margin || y > size.height - 1 - margin ||
        (!options.mask.empty() && options.mask.at<std::uint8_t>(nearest) == 0) ||
        !area.contains(nearest)) {
      keep[i] = 0;
      continue;
    }
    if (!misfit_rejected.empty() && misfit_rejected[i]) {
      keep[i] = 0;
      ++out.rejected_misfit;
      continue;
    }
    if (partial_beads && (x < r || y < r || x > size.width - 1 - r || y > size.height - 1 - r)) {
      if (detail::VisibleFraction(x, y, r, size) < options.min_visible) {
        keep[i] = 0;
        continue;
      }
      partial[i] = 1;
    }
    const int gx = std::clamp(static_cast<int>(x / cell), 0, gw - 1), gy = std::clamp(static_cast<int>(y / cell), 0, gh - 1);
    for (int yy = std::max(0, gy - 1); yy <= std::min(gh - 1, gy + 1) && keep[i]; ++yy)
      for (int xx = std::max(0, gx - 1); xx <= std::min(gw - 1, gx + 1); ++xx)
        for (std::size_t j : grid[static_cast<std::size_t>(yy) * gw + xx])
          if (std::hypot(c[j].x - x, c[j].y - y) < min_sep) keep[i] = 0;
    if (keep[i]) grid[static_cast<std::size_t>(gy) * gw + gx].push_back(i);
  }
  std::vector<double> signals;
  for (std::size_t i = 0; i < n; ++i)
    if (keep[i]) signals.push_back(c[i].signal);
  double median = 1.0;
  if (!signals.empty()) {
    std::nth_element(signals.begin(), signals.begin() + signals.size() / 2, signals.end());
    median = signals[signals.size() / 2];
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (!keep[i]) continue;
    out.Add(c[i].x, c[i].y, c[i].signal, std::min(1.0, c[i].signal / median));
    out.misfit.back() = c[i].misfit;
    out.partial.back() = static_cast<std::uint8_t>(partial[i]);
  }
  return out;
}

}  // namespace

std::vector<double> BlobDiameters(const cv::Mat& frame, Look look) {
  cv::Mat grey, binary, distance, labels;
  if (frame.depth() == CV_8U) {
    grey = frame;
  } else {
    cv::Mat f;
    ToFloat(frame, &f);
    f.convertTo(grey, CV_8U, 255.0);
  }
  cv::threshold(grey, binary, 0, 255, (look == Look::kBackLit ? cv::THRESH_BINARY_INV : cv::THRESH_BINARY) | cv::THRESH_OTSU);
  cv::distanceTransform(binary, distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  const int n = cv::connectedComponents(binary, labels, 8, CV_32S);
  std::vector<double> largest(static_cast<std::size_t>(n), 0.0);
  for (int y = 0; y < labels.rows; ++y) {
    const int* l = labels.ptr<int>(y);
    const float* dist = distance.ptr<float>(y);
    for (int x = 0; x < labels.cols; ++x) largest[l[x]] = std::max(largest[l[x]], static_cast<double>(dist[x]));
  }
  std::vector<double> out;
  for (int i = 1; i < n; ++i)
    if (2.0 * largest[i] >= 3.0) out.push_back(2.0 * largest[i]);
  return out;
}

namespace {

// What LocateOptions mean for one frame: the defaults resolved (docs/video.md, Detection).
struct LocateSettings {
  double d, r;                // bead diameter and radius [px]
  bool back;                  // back-lit (optical density, bead fit) or front-lit (spot centroid)
  double min_sep, min_signal;  // least separation [px]; threshold on the matched filter
  bool partial_beads;         // back-lit beads cut by the border are fitted on their visible part
  double margin;              // beads whose centre is closer to the border are dropped [px]
  double spot_sigma;          // front-lit specular spot [px]
  cv::Rect area;              // the ROI within the frame (the whole frame without one)
};

LocateSettings ResolveLocateSettings(const LocateOptions& options, cv::Size size) {
  LocateSettings s;
  s.d = options.diameter_px;
  s.r = 0.5 * s.d;
  s.back = options.look == Look::kBackLit;
  s.min_sep = options.min_separation_px > 0 ? options.min_separation_px : 0.6 * s.d;
  s.min_signal = options.min_signal > 0 ? options.min_signal : (s.back ? 0.3 : 0.1);
  // Back-lit beads cut by the frame border are fitted with the visible part of their disc.
  s.partial_beads = s.back && options.deblend && options.edge_margin_px < 0;
  s.margin = options.edge_margin_px >= 0 ? options.edge_margin_px : (s.partial_beads ? -s.r : s.r);
  s.spot_sigma = options.spot_sigma_px > 0 ? options.spot_sigma_px : 0.12 * s.d;
  const cv::Rect frame(0, 0, size.width, size.height);
  s.area = options.roi.area() > 0 ? (options.roi & frame) : frame;
  return s;
}

// Step 1 (Normalise): ws->image the frame in [0, 1], ws->envelope its brightness envelope B,
// ws->normalised N (back-lit the optical density -ln(I / B), and ws->fixed round(4096 N) for the
// matched filter; front-lit (I - box(I, 2 d)) / B).
void NormaliseFrame(const cv::Mat& frame, const LocateSettings& s, LocateWorkspace* ws) {
  ToFloat(frame, &ws->image);
  Envelope(ws->image, s.d, !s.back, &ws->envelope, &ws->scratch);
  if (s.back) {
    // Optical density D = -ln(I / B): beads ~ -ln(transmission), gaps ~ 0, and overlapping
    // blurred shadows add (see Profile). Also round(4096 D) for the matched filter below.
    detail::NormaliseBackLit(ws->image, ws->envelope, &ws->normalised, &ws->fixed);
  } else {
    // (I - box(I, 2 d)) / B: the local mean is removed before dividing by the envelope. (The
    // reverse order, I / B - box(I / B), turns the plate next to a pile into a bright band: where
    // B falls from the beads' level to the plate's within a block, I / B rises from ~0.2 to ~1
    // and the box mean lags behind it.) Here the plate is ~0 wherever it is, with noise
    // read_noise / B, and a spot is its height over the local mean in units of B.
    cv::blur(ws->image, ws->scratch, cv::Size(Odd(2 * s.d), Odd(2 * s.d)), cv::Point(-1, -1), cv::BORDER_REFLECT);
    cv::subtract(ws->image, ws->scratch, ws->normalised);
    cv::divide(ws->normalised, ws->envelope, ws->normalised);
  }
}

// A local maximum of the matched filter: the start of the refinement and its signal.
struct PeakCandidate {
  double x, y, signal;
};

// Step 2 (Candidates): the matched filter into ws->filtered, then its local maxima inside the
// area, each the maximum of its (2 half + 1)^2 window (half ~ min_sep / 2) and above min_signal.
std::vector<PeakCandidate> FindPeakCandidates(const LocateSettings& s, LocateWorkspace& ws) {
  if (s.back) {
    // Two box passes of width ~0.43 d approximate a Gaussian of sigma ~ d/4 at O(1) cost per pixel,
    // in 16-bit fixed point (steps of 1/4096 in optical density, N <= -ln(1e-3) = 6.9 fits;
    // OpenCV's integer box filter takes half the time of the float one).
    // (Exact integer sums, rounded as cv::blur rounds; fast_filters.hpp.)
    constexpr float kFixed = 4096.0f;
    detail::BoxBlurTwice16(ws.fixed, Odd(0.43 * s.d), 1.0f / kFixed, &ws.filtered);
  } else {
    cv::GaussianBlur(ws.normalised, ws.filtered, cv::Size(0, 0), s.spot_sigma, s.spot_sigma, cv::BORDER_REFLECT);
  }
  const int half = std::max(1, static_cast<int>(std::lround(0.5 * s.min_sep)));
  const cv::Rect& area = s.area;
  std::vector<PeakCandidate> candidates;
  const cv::Mat& f = ws.filtered;
  // Pixels at least as high as their 8 neighbours and above min_signal (vectorised), then the
  // exact test on those few: strict on earlier pixels, non-strict on later ones (one maximum per
  // plateau), the maximum of its (2 half + 1)^2 window.
  detail::LocalPeaks(f, static_cast<float>(s.min_signal), &ws.peaks);
  // With partial beads the border pixels are candidates too (pixels beyond the border count as
  // lower): the centre of a bead cut by the border may lie outside the frame.
  const int border = s.partial_beads ? 0 : 1;
  for (int y = std::max(area.y, border); y < std::min(area.y + area.height, f.rows - border); ++y) {
    const float* row = f.ptr<float>(y);
    const float* up = f.ptr<float>(std::max(0, y - 1));
    const float* down = f.ptr<float>(std::min(f.rows - 1, y + 1));
    const std::uint8_t* peak = ws.peaks.ptr<std::uint8_t>(y);
    const bool edge_row = y == 0 || y == f.rows - 1;
    const int x_end = std::min(area.x + area.width, f.cols - border);
    for (int x = std::max(area.x, border); x < x_end; ++x) {
      if (!peak[x]) {
        // Most pixels are not peaks: skip them 8 at a time.
        while (x + 8 <= x_end) {
          std::uint64_t eight;
          std::memcpy(&eight, peak + x, 8);
          if (eight != 0) break;
          x += 8;
        }
        if (x >= x_end || !peak[x]) continue;
      }
      const float v = row[x];
      const bool on_border = edge_row || x == 0 || x == f.cols - 1;
      if (on_border) {
        if (!IsBorderPeak(f, x, y)) continue;
      } else if (!(v > up[x - 1] && v > up[x] && v > up[x + 1] && v > row[x - 1] && v >= row[x + 1] && v >= down[x - 1] &&
                   v >= down[x] && v >= down[x + 1])) {
        continue;
      }
      if (!IsWindowMaximum(f, x, y, half)) continue;
      // Start of the refinement: vertex of the parabola through the maximum and its neighbours.
      double sx = static_cast<double>(x), sy = static_cast<double>(y);
      if (s.back && !on_border) {
        const double cxx = row[x - 1] - 2.0 * v + row[x + 1], cyy = up[x] - 2.0 * v + down[x];
        if (cxx < 0) sx += std::clamp(0.5 * (row[x - 1] - row[x + 1]) / cxx, -0.5, 0.5);
        if (cyy < 0) sy += std::clamp(0.5 * (up[x] - down[x]) / cyy, -0.5, 0.5);
      }
      candidates.push_back({sx, sy, static_cast<double>(v)});
    }
  }
  return candidates;
}

// Step 3, the start of the back-lit fit: each bead at its candidate with the plateau height A =
// the mean of N over the central disc of radius r/2.
std::vector<Bead> StartBeadsAtCandidates(const cv::Mat& normalised, const std::vector<PeakCandidate>& candidates, double r) {
  const std::size_t n = candidates.size();
  std::vector<Bead> beads(n);
  for (std::size_t i = 0; i < n; ++i) {
    const int cx = static_cast<int>(candidates[i].x), cy = static_cast<int>(candidates[i].y);
    const int h = std::max(1, static_cast<int>(0.5 * r));
    double sum = 0.0;
    int count = 0;
    for (int y = std::max(0, cy - h); y <= std::min(normalised.rows - 1, cy + h); ++y) {
      const float* row = normalised.ptr<float>(y);
      for (int x = std::max(0, cx - h); x <= std::min(normalised.cols - 1, cx + h); ++x)
        if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= h * h) {
          sum += row[x];
          ++count;
        }
    }
    beads[i] = {candidates[i].x, candidates[i].y, count > 0 ? sum / count : 0.0};
  }
  return beads;
}

// The single-bead profile of the frame: the absorbed fraction a from the median plateau optical
// density of the beads.
Profile FrameBeadProfile(const std::vector<Bead>& beads, double r, double edge_sigma) {
  const std::size_t n = beads.size();
  double typical = 0.0;
  if (n > 0) {
    std::vector<double> sorted(n);
    for (std::size_t i = 0; i < n; ++i) sorted[i] = beads[i].amplitude;
    std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
    typical = std::max(0.0, sorted[n / 2]);
  }
  return Profile(r, edge_sigma, 1.0 - std::exp(-typical));
}

// Step 3, the fit sweeps: `fit_sweeps` Gauss-Newton sweeps over all beads against the model of
// all of them (ws->model, drawn here). A bead whose fit runs more than r/2 from its candidate
// keeps its last estimate. Step 5: beads whose support reaches the border (with partial beads)
// see only part of their disc: their fit starts further from the centre (which may lie outside
// the frame), so they take Gauss-Newton steps until the step is below 0.01 px (at most
// kBorderSteps), each redrawn in the model, and may move up to r from the candidate.
void SweepBeadFits(const Profile& profile, const std::vector<PeakCandidate>& candidates, const LocateSettings& s, int fit_sweeps,
                   LocateWorkspace* ws, std::vector<Bead>* beads, std::vector<double>* misfit) {
  const std::size_t n = candidates.size();
  const double r = s.r;
  const double window = profile.outer;  // the whole support of the bead
  ws->model.create(ws->normalised.size(), CV_32F);
  ws->model.setTo(0.0f);
  for (const Bead& b : *beads) Splat(ws->model, b.x, b.y, b.amplitude, profile);
  FitScratch scratch;
  constexpr int kBorderSteps = 8;
  const double reach = profile.outer;
  const int cols = ws->normalised.cols, rows = ws->normalised.rows;
  std::vector<char> at_border(n, 0);
  if (s.partial_beads)
    for (std::size_t i = 0; i < n; ++i)
      at_border[i] = candidates[i].x < reach || candidates[i].y < reach || candidates[i].x > cols - 1 - reach ||
                     candidates[i].y > rows - 1 - reach;
  for (int sweep = 0; sweep < fit_sweeps; ++sweep) {
    const bool last = sweep + 1 == fit_sweeps;
    for (std::size_t i = 0; i < n; ++i) {
      Bead b = (*beads)[i];
      const cv::Point2d start(candidates[i].x, candidates[i].y);
      if (at_border[i]) {
        for (int step = 0; step < kBorderSteps; ++step) {
          const Bead before = b;
          if (!FitStep(ws->normalised, ws->model, profile, window, start, r, true, &scratch, &b, &(*misfit)[i])) break;
          if (std::hypot(b.x - before.x, b.y - before.y) < 0.01) break;
        }
        (*beads)[i] = b;
        continue;
      }
      // A fit that runs off (more than r/2 from the candidate) keeps the last estimate.
      if (!FitStep(ws->normalised, ws->model, profile, window, start, 0.5 * r, !last, &scratch, &b, &(*misfit)[i])) continue;
      (*beads)[i] = b;
    }
  }
}

// Steps 3-5 back-lit: the candidates refined in place, either by the fit of every bead with its
// neighbours modelled followed by the goodness-of-fit cut (deblend; returns the rejected, 1), or
// by the plain centroid of N (returns no cut: empty). *misfit gets each fitted bead's misfit.
std::vector<char> RefineBackLit(const LocateOptions& options, const LocateSettings& s, LocateWorkspace* ws,
                                std::vector<PeakCandidate>* candidates, std::vector<double>* misfit) {
  const std::size_t n = candidates->size();
  const double s_e = options.edge_sigma_px;
  std::vector<Bead> beads = StartBeadsAtCandidates(ws->normalised, *candidates, s.r);
  if (!options.deblend) {
    for (std::size_t i = 0; i < n; ++i)
      RefineCentroid(ws->normalised, s.r + 2.0 * s_e, s.r, options.refine_iterations, &(*candidates)[i].x, &(*candidates)[i].y);
    return {};
  }
  const Profile profile = FrameBeadProfile(beads, s.r, s_e);
  SweepBeadFits(profile, *candidates, s, options.fit_sweeps, ws, &beads, misfit);
  std::vector<char> misfit_rejected;  // empty: no cut
  if (options.max_misfit > 0) {
    std::vector<cv::Point2d> starts(n);
    for (std::size_t i = 0; i < n; ++i) starts[i] = {(*candidates)[i].x, (*candidates)[i].y};
    std::vector<double> cuts;
    misfit_rejected = RejectMisfits(ws->normalised, ws->model, profile, starts, 0.5 * s.r, options.max_misfit, options.misfit_factor, &beads,
                                    misfit, &cuts);
    // Step 4b: dark lines across the beads, modelled as bands beside them (nothing to do without
    // a chain of rejected candidates).
    if (options.model_dark_bands) ModelDarkBands(ws->normalised, ws->model, profile, starts, s.r, s_e, cuts, &beads, misfit, &misfit_rejected);
  }
  for (std::size_t i = 0; i < n; ++i) {
    (*candidates)[i].x = beads[i].x;
    (*candidates)[i].y = beads[i].y;
  }
  return misfit_rejected;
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
  const LocateSettings s = ResolveLocateSettings(options, frame.size());

  // 1. Normalise (several populations: their own candidates, fit and cut, populations.hpp).
  NormaliseFrame(frame, s, &ws);
  if (!options.populations.empty()) return LocatePopulations(ws.normalised, options);
  // 2. Matched filter and local maxima.
  std::vector<PeakCandidate> candidates = FindPeakCandidates(s, ws);
  // 3.-5. Refinement: back-lit the fit with the neighbours modelled, the goodness-of-fit cut and
  // the beads cut by the border; front-lit the centroid of the spot.
  const std::size_t n = candidates.size();
  std::vector<double> misfit(n, std::numeric_limits<double>::quiet_NaN());
  std::vector<char> misfit_rejected;  // empty: no cut
  if (s.back) {
    misfit_rejected = RefineBackLit(options, s, &ws, &candidates, &misfit);
  } else {
    // The centroid is taken on the frame itself, not on N: a centroid does not depend on the
    // scale of the values, but it does on a scale that varies across the spot, and B does (next
    // to empty regions, around isolated beads: 0.055 px RMS on a pile's edge beads against 0.030
    // px on I). The slow illumination gradient of I shifts a spot by ~ grad(ln I) sigma^2, a few
    // 1e-3 px for 15 % across the frame.
    const double window = 2.5 * s.spot_sigma;
    for (std::size_t i = 0; i < n; ++i) RefineCentroid(ws.image, window, s.r, options.refine_iterations, &candidates[i].x, &candidates[i].y);
  }
  // 4.-6. The selection: the cut applied, merges, margins, partial beads, ROI, mask, confidence.
  std::vector<Selected> beads(n);
  for (std::size_t i = 0; i < n; ++i) beads[i] = {candidates[i].x, candidates[i].y, candidates[i].signal, misfit[i]};
  return SelectBeads(beads, frame.size(), s.area, options, s.min_sep, s.margin, s.partial_beads, misfit_rejected);
}

}  // namespace hopper::video
