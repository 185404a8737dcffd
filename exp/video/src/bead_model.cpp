// Back-lit bead models of any radial profile, their Gauss-Newton fit with the neighbours
// modelled (see bead_model.hpp).
#include "bead_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace hopper::video::detail {

bool CholeskySolve4(const double h[4][4], const double g[4], double delta[4]) {
  double l[4][4] = {};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j <= i; ++j) {
      double sum = h[i][j];
      for (int k = 0; k < j; ++k) sum -= l[i][k] * l[j][k];
      if (i == j) {
        if (!(sum > 1e-9 * (1.0 + h[i][i]))) return false;
        l[i][i] = std::sqrt(sum);
      } else {
        l[i][j] = sum / l[j][j];
      }
    }
  double z[4];
  for (int i = 0; i < 4; ++i) {
    double sum = g[i];
    for (int k = 0; k < i; ++k) sum -= l[i][k] * z[k];
    z[i] = sum / l[i][i];
  }
  for (int i = 3; i >= 0; --i) {
    double sum = z[i];
    for (int k = i + 1; k < 4; ++k) sum -= l[k][i] * delta[k];
    delta[i] = sum / l[i][i];
  }
  return true;
}

namespace {

double Edge(double rho, double radius, double sigma) { return 0.5 * std::erfc((rho - radius) / (std::sqrt(2.0) * sigma)); }

// Solves the symmetric positive 4 x 4 system h delta = g (Cholesky); false when singular or the
// solution is not finite.
bool Solve4(const double h[4][4], const double g[4], double delta[4]) {
  return CholeskySolve4(h, g, delta) && std::isfinite(delta[0]) && std::isfinite(delta[1]) && std::isfinite(delta[2]) &&
         std::isfinite(delta[3]);
}

// Calls f(x, y, q) for the pixels of the frame within the support of a bead at (cx, cy).
template <typename F>
void ForSupport(const cv::Size& size, double cx, double cy, double outer, F&& f) {
  const double outer2 = outer * outer;
  const int y0 = std::max(0, static_cast<int>(std::ceil(cy - outer))), y1 = std::min(size.height - 1, static_cast<int>(std::floor(cy + outer)));
  for (int y = y0; y <= y1; ++y) {
    const double dy = y - cy, h2 = outer2 - dy * dy;
    if (h2 < 0) continue;
    const double h = std::sqrt(h2);
    const int x0 = std::max(0, static_cast<int>(std::ceil(cx - h))), x1 = std::min(size.width - 1, static_cast<int>(std::floor(cx + h)));
    for (int x = x0; x <= x1; ++x) {
      const double dx = x - cx;
      f(x, y, dx * dx + dy * dy);
    }
  }
}

}  // namespace

RadialProfile RadialProfile::Opaque(double radius_px, double edge_sigma_px, double absorbed) {
  RadialProfile p;
  p.radius = radius_px;
  p.outer = radius_px + 2.5 * edge_sigma_px;
  p.outer2 = p.outer * p.outer;
  const int n = static_cast<int>(p.outer2 * kInvStep) + 2;
  p.table_.resize(n + 1);
  const double a = std::clamp(absorbed, 0.0, 0.999);
  const double od = a > 1e-6 ? -std::log(1.0 - a) : 1.0;
  for (int i = 0; i <= n; ++i) {
    const double rho = std::sqrt(i / kInvStep);
    const double e = rho >= p.outer ? 0.0 : Edge(rho, radius_px, edge_sigma_px);
    p.table_[i] = a > 1e-6 ? -std::log(1.0 - a * e) / od : e;
  }
  return p;
}

RadialProfile RadialProfile::Glass(double radius_px, double edge_sigma_px, double ring, double centre, double fraction) {
  RadialProfile p;
  p.radius = radius_px;
  p.outer = radius_px + 2.5 * edge_sigma_px;
  p.outer2 = p.outer * p.outer;
  const int n = static_cast<int>(p.outer2 * kInvStep) + 2;
  p.table_.resize(n + 1);
  double top = 0.0;
  for (int i = 0; i <= n; ++i) {
    const double rho = std::sqrt(i / kInvStep);
    if (rho >= p.outer) {
      p.table_[i] = 0.0;
      continue;
    }
    const double t = 1.0 - (1.0 - ring) * Edge(rho, radius_px, edge_sigma_px) + (centre - ring) * Edge(rho, fraction * radius_px, edge_sigma_px);
    p.table_[i] = -std::log(std::max(1e-3, t));
    top = std::max(top, p.table_[i]);
  }
  for (double& v : p.table_) v /= std::max(1e-9, top);
  return p;
}

RadialProfile RadialProfile::For(const Population& pop, double edge_sigma_px, double absorbed) {
  return pop.look == BeadLook::kGlass
             ? Glass(0.5 * pop.diameter_px, edge_sigma_px, pop.ring_transmission, pop.centre_transmission, pop.centre_fraction)
             : Opaque(0.5 * pop.diameter_px, edge_sigma_px, absorbed);
}

double RadialProfile::ValueSlope(double q, double* slope) const {
  if (q >= outer2 || q < 0) {
    *slope = 0.0;
    return 0.0;
  }
  const double u = q * kInvStep;
  const int i = static_cast<int>(u);
  const double dv = table_[i + 1] - table_[i];
  *slope = dv * kInvStep;
  return table_[i] + (u - i) * dv;
}

double RadialProfile::Value(double q) const {
  double slope;
  return ValueSlope(q, &slope);
}

void Splat(cv::Mat& model, const ModelBead& bead, double sign) {
  const double a = sign * bead.amplitude;
  ForSupport(model.size(), bead.x, bead.y, bead.profile->outer,
             [&](int x, int y, double q) { model.at<float>(y, x) += static_cast<float>(a * bead.profile->Value(q)); });
}

BeadFit Evaluate(const cv::Mat& values, const cv::Mat& model, const ModelBead& bead) {
  double ss = 0.0, p2 = 0.0;
  ForSupport(values.size(), bead.x, bead.y, bead.profile->outer, [&](int x, int y, double q) {
    const double p = bead.profile->Value(q);
    const double r = values.at<float>(y, x) - model.at<float>(y, x) - bead.baseline;
    p2 += p * p;
    ss += r * r;
  });
  BeadFit fit;
  fit.ok = p2 > 0;
  fit.misfit = ss / std::max(1e-12, bead.amplitude * bead.amplitude * p2);
  return fit;
}

BeadFit FitBead(const cv::Mat& values, cv::Mat& model, ModelBead* bead, int steps, double max_move) {
  bool ok = true;
  for (int step = 0; step < steps; ++step) {
    const double cx = bead->x, cy = bead->y, a = bead->amplitude, b = bead->baseline;
    double h[4][4] = {}, g[4] = {};
    // Residuals against the model without this bead, evaluated with this bead's current model.
    ForSupport(values.size(), cx, cy, bead->profile->outer, [&](int x, int y, double q) {
      double slope;
      const double p = bead->profile->ValueSlope(q, &slope);
      const double r = values.at<float>(y, x) - model.at<float>(y, x) - b;  // model holds A P already
      const double j[4] = {-2.0 * a * slope * (x - cx), -2.0 * a * slope * (y - cy), p, 1.0};
      for (int u = 0; u < 4; ++u) {
        g[u] += j[u] * r;
        for (int v = 0; v <= u; ++v) h[u][v] += j[u] * j[v];
      }
    });
    for (int u = 0; u < 4; ++u)
      for (int v = u + 1; v < 4; ++v) h[u][v] = h[v][u];
    double delta[4];
    if (!Solve4(h, g, delta)) {
      ok = false;
      break;
    }
    const double len = std::hypot(delta[0], delta[1]);
    const double cap = len > 1.0 ? 1.0 / len : 1.0;
    const double nx = cx + cap * delta[0], ny = cy + cap * delta[1];
    if (std::hypot(nx - bead->start_x, ny - bead->start_y) > max_move) {
      ok = step > 0;
      break;
    }
    Splat(model, *bead, -1.0);
    bead->x = nx;
    bead->y = ny;
    bead->amplitude = std::max(0.0, a + cap * delta[2]);
    bead->baseline = b + cap * delta[3];
    Splat(model, *bead, 1.0);
    if (cap * len < 1e-3) break;
  }
  BeadFit fit = Evaluate(values, model, *bead);
  fit.ok = fit.ok && ok;
  return fit;
}

double VisibleFraction(double x, double y, double r, cv::Size size) {
  const int x0 = static_cast<int>(std::floor(x - r)), x1 = static_cast<int>(std::ceil(x + r));
  const int y0 = static_cast<int>(std::floor(y - r)), y1 = static_cast<int>(std::ceil(y + r));
  int all = 0, in = 0;
  for (int yy = y0; yy <= y1; ++yy)
    for (int xx = x0; xx <= x1; ++xx) {
      if ((xx - x) * (xx - x) + (yy - y) * (yy - y) > r * r) continue;
      ++all;
      in += xx >= 0 && yy >= 0 && xx < size.width && yy < size.height;
    }
  return all > 0 ? static_cast<double>(in) / all : 0.0;
}

}  // namespace hopper::video::detail
