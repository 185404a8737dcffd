// Several bead populations in one back-lit frame: one matched filter and one bead model per
// population, conflicts between populations decided by a swap test in the joint model, the
// goodness-of-fit cut per population; linking within each population; a bidisperse synthetic
// flow (method in exp/video/populations.hpp).
#include "exp/video/populations.hpp"

#include <fmt/format.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "bead_model.hpp"
#include "core/error.hpp"
#include "track_fields.hpp"

namespace hopper::video {

bool ParseBeadLook(std::string_view text, BeadLook* look) {
  if (text == "opaque") {
    *look = BeadLook::kOpaque;
    return true;
  }
  if (text == "glass") {
    *look = BeadLook::kGlass;
    return true;
  }
  return false;
}

const char* ToString(BeadLook look) { return look == BeadLook::kGlass ? "glass" : "opaque"; }

bool Population::Validate(std::string* why) const {
  auto fail = [&](const std::string& m) {
    *why = fmt::format("population \"{}\": {}", name, m);
    return false;
  };
  if (name.empty() || name.find_first_of("/ ,") != std::string::npos)
    return fail("name must be non-empty, without '/', ',' or spaces");
  if (!(diameter_px >= 3.0 && diameter_px <= 200.0)) return fail(fmt::format("diameter_px = {} violates 3 <= diameter_px <= 200", diameter_px));
  if (!(min_signal >= 0.0 && min_signal < 5.0)) return fail(fmt::format("min_signal = {} violates 0 <= min_signal < 5", min_signal));
  if (!(ring_transmission >= 0.0 && ring_transmission < centre_transmission && centre_transmission <= 1.0))
    return fail(fmt::format("ring_transmission = {} / centre_transmission = {} violate 0 <= ring < centre <= 1", ring_transmission,
                            centre_transmission));
  if (!(centre_fraction > 0.0 && centre_fraction < 1.0))
    return fail(fmt::format("centre_fraction = {} violates 0 < centre_fraction < 1", centre_fraction));
  return true;
}

namespace {

using detail::BeadFit;
using detail::ModelBead;
using detail::RadialProfile;

struct Candidate {
  double x, y, signal;
  int pop;
};

double Median(std::vector<double> v, double fallback) {
  if (v.empty()) return fallback;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Step 1: matched filter of population p (correlation with its profile of unit sum) and its
// local maxima in a window of 0.6 d above min_signal, with the parabola vertex as start.
void FindCandidates(const cv::Mat& n, const RadialProfile& profile, const Population& pop, int p, const cv::Rect& area,
                    std::vector<Candidate>* out) {
  const int reach = static_cast<int>(std::ceil(profile.outer));
  cv::Mat kernel(2 * reach + 1, 2 * reach + 1, CV_32F);
  for (int y = -reach; y <= reach; ++y)
    for (int x = -reach; x <= reach; ++x) kernel.at<float>(y + reach, x + reach) = static_cast<float>(profile.Value(x * x + y * y));
  kernel /= cv::sum(kernel)[0];
  cv::Mat f, dilated, peaks;
  cv::filter2D(n, f, CV_32F, kernel, cv::Point(-1, -1), 0.0, cv::BORDER_REFLECT);
  const int half = std::max(1, static_cast<int>(std::lround(0.3 * pop.diameter_px)));
  cv::dilate(f, dilated, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * half + 1, 2 * half + 1)), cv::Point(-1, -1), 1,
             cv::BORDER_REPLICATE);
  const float threshold = static_cast<float>(pop.min_signal > 0 ? pop.min_signal : 0.3);
  for (int y = area.y; y < area.y + area.height; ++y) {
    const float* row = f.ptr<float>(y);
    const float* dil = dilated.ptr<float>(y);
    for (int x = area.x; x < area.x + area.width; ++x) {
      const float v = row[x];
      if (v < threshold || v < dil[x]) continue;
      double sx = x, sy = y;
      if (x > 0 && y > 0 && x < f.cols - 1 && y < f.rows - 1) {
        const double cxx = row[x - 1] - 2.0 * v + row[x + 1], cyy = f.at<float>(y - 1, x) - 2.0 * v + f.at<float>(y + 1, x);
        if (cxx < 0) sx += std::clamp(0.5 * (row[x - 1] - row[x + 1]) / cxx, -0.5, 0.5);
        if (cyy < 0) sy += std::clamp(0.5 * (f.at<float>(y - 1, x) - f.at<float>(y + 1, x)) / cyy, -0.5, 0.5);
      }
      out->push_back({sx, sy, static_cast<double>(v), p});
    }
  }
}

// Least-squares amplitude of a profile at (x, y) (no baseline) and the normalised correlation
// of the profile with N over its support.
void ProjectAndCorrelate(const cv::Mat& n, const RadialProfile& profile, double cx, double cy, double* amplitude, double* correlation) {
  double sp = 0, sv = 0, spp = 0, svv = 0, spv = 0, m = 0;
  const int r = static_cast<int>(std::ceil(profile.outer));
  for (int y = std::max(0, static_cast<int>(cy) - r); y <= std::min(n.rows - 1, static_cast<int>(cy) + r + 1); ++y)
    for (int x = std::max(0, static_cast<int>(cx) - r); x <= std::min(n.cols - 1, static_cast<int>(cx) + r + 1); ++x) {
      const double q = (x - cx) * (x - cx) + (y - cy) * (y - cy);
      if (q >= profile.outer2) continue;
      const double p = profile.Value(q), v = n.at<float>(y, x);
      sp += p;
      sv += v;
      spp += p * p;
      svv += v * v;
      spv += p * v;
      m += 1;
    }
  *amplitude = spp > 0 ? std::max(0.0, spv / spp) : 0.0;
  const double cov = spv - sp * sv / std::max(1.0, m), vp = spp - sp * sp / std::max(1.0, m), vv = svv - sv * sv / std::max(1.0, m);
  *correlation = vp > 0 && vv > 0 ? cov / std::sqrt(vp * vv) : -1.0;
}

// Sum of squared residuals of N - model over a box.
double BoxSsr(const cv::Mat& n, const cv::Mat& model, const cv::Rect& box) {
  double ss = 0.0;
  for (int y = box.y; y < box.y + box.height; ++y) {
    const float* v = n.ptr<float>(y);
    const float* m = model.ptr<float>(y);
    for (int x = box.x; x < box.x + box.width; ++x) ss += (v[x] - m[x]) * (v[x] - m[x]);
  }
  return ss;
}

// Groups of candidates closer than 0.6 (r_i + r_j): union-find over pairs found by a sweep in x.
std::vector<std::vector<std::size_t>> ConflictGroups(const std::vector<Candidate>& c, const std::vector<Population>& pops) {
  const std::size_t n = c.size();
  double r_max = 0.0;
  for (const Population& p : pops) r_max = std::max(r_max, 0.5 * p.diameter_px);
  std::vector<std::size_t> order(n), parent(n);
  std::iota(order.begin(), order.end(), 0);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](std::size_t a) {
    while (parent[a] != a) a = parent[a] = parent[parent[a]];
    return a;
  };
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return c[a].x < c[b].x; });
  for (std::size_t k = 0; k < n; ++k) {
    const Candidate& a = c[order[k]];
    for (std::size_t l = k + 1; l < n && c[order[l]].x - a.x < 1.2 * r_max; ++l) {
      const Candidate& b = c[order[l]];
      const double limit = 0.3 * (pops[a.pop].diameter_px + pops[b.pop].diameter_px);
      if (std::hypot(a.x - b.x, a.y - b.y) < limit) parent[find(order[k])] = find(order[l]);
    }
  }
  std::vector<std::vector<std::size_t>> by_root(n);
  for (std::size_t i = 0; i < n; ++i) by_root[find(i)].push_back(i);
  std::vector<std::vector<std::size_t>> groups;
  for (auto& g : by_root)
    if (!g.empty()) groups.push_back(std::move(g));
  return groups;
}

// The fitted beads of the frame, one per candidate, `active` the ones in the model.
struct Frame {
  const cv::Mat& n;
  cv::Mat model;
  std::vector<ModelBead> beads;
  std::vector<char> active;
  std::vector<double> misfit;
  std::vector<char> at_border;
  std::vector<ModelBead> initial;  // the candidates as first drawn
  void Fit(std::size_t i, int steps) {
    const double move = at_border[i] ? beads[i].profile->radius : 0.5 * beads[i].profile->radius;
    misfit[i] = detail::FitBead(n, model, &beads[i], at_border[i] ? 6 : steps, move).misfit;
  }
  // Bead i (in the model) fitted from several starts across the visible part of its disc: the
  // candidate (cx, cy) stepped inward along the border normal by 0, r/2, r and along the border by
  // -r/2, 0, r/2; the one leaving the least sum of squared residuals over `box` is kept.
  void FitFromStarts(std::size_t i, const cv::Rect& box, double cx, double cy);
  void Sweep() {
    for (std::size_t i = 0; i < beads.size(); ++i)
      if (active[i]) Fit(i, 1);
  }
};

void Frame::FitFromStarts(std::size_t i, const cv::Rect& box, double cx, double cy) {
  ModelBead& b = beads[i];
  const double r = b.profile->radius;
  double nx = cx < r ? 1.0 : (cx > n.cols - 1 - r ? -1.0 : 0.0);
  double ny = cy < r ? 1.0 : (cy > n.rows - 1 - r ? -1.0 : 0.0);
  const double len = std::hypot(nx, ny);
  if (len == 0) {
    Fit(i, 2);
    return;
  }
  nx /= len;
  ny /= len;
  const ModelBead first = b;
  ModelBead best = b;
  double best_ss = std::numeric_limits<double>::infinity(), best_misfit = misfit[i];
  for (const double a : {0.0, 0.5, 1.0})
    for (const double t : {0.0, -0.5, 0.5}) {
      detail::Splat(model, b, -1.0);
      b = first;
      b.x = b.start_x = cx + r * (a * nx - t * ny);
      b.y = b.start_y = cy + r * (a * ny + t * nx);
      detail::Splat(model, b, 1.0);
      Fit(i, 2);
      const double ss = BoxSsr(n, model, box);
      if (ss < best_ss) {
        best_ss = ss;
        best = b;
        best_misfit = misfit[i];
      }
    }
  detail::Splat(model, b, -1.0);
  b = best;
  misfit[i] = best_misfit;
  detail::Splat(model, b, 1.0);
}

// The box around a group's beads (each bead's support, widened by its radius for a group at the
// border, where a fit may move that far), within the frame.
cv::Rect GroupBox(const Frame& fr, const std::vector<std::size_t>& g, bool border) {
  cv::Rect box;
  for (const std::size_t i : g) {
    const ModelBead& b = fr.beads[i];
    const int o = static_cast<int>(std::ceil(b.profile->outer + (border ? b.profile->radius : 0.0)));
    const cv::Rect r(static_cast<int>(std::floor(b.x)) - o, static_cast<int>(std::floor(b.y)) - o, 2 * o + 2, 2 * o + 2);
    box = box.area() > 0 ? (box | r) : r;
  }
  return box & cv::Rect(0, 0, fr.n.cols, fr.n.rows);
}

// Energy of bead i's model in the frame, sum (A P)^2 over its support.
double ModelEnergy(const Frame& fr, std::size_t i) {
  const ModelBead& b = fr.beads[i];
  const int o = static_cast<int>(std::ceil(b.profile->outer));
  double e = 0.0;
  for (int y = std::max(0, static_cast<int>(b.y) - o); y <= std::min(fr.n.rows - 1, static_cast<int>(b.y) + o + 1); ++y)
    for (int x = std::max(0, static_cast<int>(b.x) - o); x <= std::min(fr.n.cols - 1, static_cast<int>(b.x) + o + 1); ++x) {
      const double p = b.amplitude * b.profile->Value((x - b.x) * (x - b.x) + (y - b.y) * (y - b.y));
      e += p * p;
    }
  return e;
}

// A conflict group with a member at the frame border. There the matched filter, reflected at the
// border, puts maxima between touching beads and at the border pixel, which chain several true
// beads (a column of glass beads along a wall) into one group, and a large opaque disc fitted
// across a glass bead's visible ring leaves less residual than that glass bead alone while its
// neighbours are not modelled. So a border group may keep several beads, one by one: each member
// not kept is fitted in the model of the kept ones (a glass member from several starts across the
// visible ring, Frame::FitFromStarts); of those whose fitted centre is clear of the kept ones (0.6
// (r_i + r_j)) and that lower the group's sum of squared residuals (after the first: by at least
// half their own model's energy), the one with the smallest misfit is kept.
class BorderGroup {
 public:
  BorderGroup(Frame& fr, const std::vector<std::size_t>& g, const std::vector<Candidate>& c, const std::vector<Population>& pops)
      : fr_(fr), g_(g), c_(c), pops_(pops), box_(GroupBox(fr, g, true)) {}
  void Decide();

 private:
  void Remove(std::size_t i) {
    detail::Splat(fr_.model, fr_.beads[i], -1.0);
    fr_.active[i] = 0;
  }
  void Add(std::size_t i) {
    detail::Splat(fr_.model, fr_.beads[i], 1.0);
    fr_.active[i] = 1;
  }
  Frame& fr_;
  const std::vector<std::size_t>& g_;
  const std::vector<Candidate>& c_;
  const std::vector<Population>& pops_;
  const cv::Rect box_;
};

// A member's trial fit is redone only when a newly kept bead comes within its reach (otherwise
// the residual over its support, hence its fit and what it explains, is unchanged).
void BorderGroup::Decide() {
  if (box_.area() == 0) return;
  for (const std::size_t i : g_)
    if (fr_.active[i]) Remove(i);
  struct Trial {
    bool valid = false;
    ModelBead bead;
    double misfit = 0.0, gain = 0.0, energy = 0.0;
  };
  std::vector<Trial> trials(g_.size());
  std::vector<std::size_t> kept;
  for (;;) {
    std::size_t best = trials.size();
    for (std::size_t k = 0; k < g_.size(); ++k) {
      const std::size_t i = g_[k];
      if (std::find(kept.begin(), kept.end(), i) != kept.end()) continue;
      Trial& t = trials[k];
      if (!t.valid) {
        const double before = BoxSsr(fr_.n, fr_.model, box_);
        // A member whose amplitude collapsed in an earlier trial (A -> 0 leaves the normal
        // equations of its centre singular) starts again from its candidate.
        if (fr_.beads[i].amplitude < 0.25 * fr_.initial[i].amplitude) fr_.beads[i] = fr_.initial[i];
        Add(i);
        if (fr_.at_border[i] && pops_[c_[i].pop].look == BeadLook::kGlass)
          fr_.FitFromStarts(i, box_, c_[i].x, c_[i].y);
        else
          fr_.Fit(i, 2);
        t = {true, fr_.beads[i], fr_.misfit[i], before - BoxSsr(fr_.n, fr_.model, box_), ModelEnergy(fr_, i)};
        Remove(i);
      }
      bool clear = true;
      for (const std::size_t j : kept)
        clear = clear && std::hypot(t.bead.x - fr_.beads[j].x, t.bead.y - fr_.beads[j].y) >=
                             0.3 * (pops_[c_[i].pop].diameter_px + pops_[c_[j].pop].diameter_px);
      const bool explains = kept.empty() ? t.gain > 0 : t.gain >= 0.5 * t.energy;
      if (clear && explains && (best == trials.size() || t.misfit < trials[best].misfit)) best = k;
    }
    if (best == trials.size()) break;
    const std::size_t i = g_[best];
    fr_.beads[i] = trials[best].bead;
    fr_.misfit[i] = trials[best].misfit;
    Add(i);
    kept.push_back(i);
    for (Trial& t : trials) {
      const double reach = t.valid ? t.bead.profile->outer + 2.0 * t.bead.profile->radius + fr_.beads[i].profile->outer : 0.0;
      if (t.valid && std::hypot(t.bead.x - fr_.beads[i].x, t.bead.y - fr_.beads[i].y) < reach) t.valid = false;
    }
  }
}

// Step 3: the swap test of each group with several members (at the border: BorderGroup).
void DecideGroups(Frame& fr, const std::vector<std::vector<std::size_t>>& groups, const std::vector<Candidate>& c,
                  const std::vector<Population>& pops) {
  for (const auto& g : groups) {
    if (g.size() < 2) continue;
    bool border = false;
    for (const std::size_t i : g) border = border || fr.at_border[i];
    if (border) {
      BorderGroup(fr, g, c, pops).Decide();
      continue;
    }
    std::size_t current = g[0];
    for (const std::size_t i : g)
      if (fr.active[i]) current = i;
    const cv::Rect box = GroupBox(fr, g, false);
    if (box.area() == 0) continue;
    std::size_t best = current;
    double best_ss = std::numeric_limits<double>::infinity();
    detail::Splat(fr.model, fr.beads[current], -1.0);
    fr.active[current] = 0;
    for (const std::size_t i : g) {
      detail::Splat(fr.model, fr.beads[i], 1.0);
      fr.active[i] = 1;
      fr.Fit(i, 2);
      const double ss = BoxSsr(fr.n, fr.model, box);
      if (ss < best_ss) {
        best_ss = ss;
        best = i;
      }
      detail::Splat(fr.model, fr.beads[i], -1.0);
      fr.active[i] = 0;
    }
    detail::Splat(fr.model, fr.beads[best], 1.0);
    fr.active[best] = 1;
  }
}

// Step 4: the goodness-of-fit cut per population in rounds (locate.cpp RejectMisfits: the
// rejected are taken out of the model and their neighbours refitted; only a bead that fitted
// poorly at first can be rejected later, except next to the border where the cut is doubled).
std::vector<char> RejectPerPopulation(Frame& fr, const std::vector<int>& pop_of, std::size_t populations, double max_misfit,
                                      double misfit_factor, std::vector<double>* cut) {
  const std::size_t n = fr.beads.size();
  std::vector<double> base(populations, max_misfit);
  for (std::size_t p = 0; p < populations; ++p) {
    std::vector<double> m;
    for (std::size_t i = 0; i < n; ++i)
      if (fr.active[i] && pop_of[i] == static_cast<int>(p) && std::isfinite(fr.misfit[i])) m.push_back(fr.misfit[i]);
    base[p] = std::max(max_misfit, std::min(misfit_factor * Median(m, 0.0), 5.0 * max_misfit));
  }
  cut->assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const ModelBead& b = fr.beads[i];
    const double near = b.profile->outer + 1.0;
    const bool border = b.x < near || b.y < near || b.x > fr.n.cols - 1 - near || b.y > fr.n.rows - 1 - near;
    (*cut)[i] = (border ? 2.0 : 1.0) * base[pop_of[i]];
  }
  const std::vector<double> initial = fr.misfit;
  std::vector<char> removed(n, 0);
  for (int round = 0; round < 6; ++round) {
    std::vector<std::size_t> fresh;
    for (std::size_t i = 0; i < n; ++i) {
      if (!fr.active[i] || !(fr.misfit[i] > (*cut)[i])) continue;
      if (round > 0 && (*cut)[i] == base[pop_of[i]] && !(initial[i] > 0.5 * (*cut)[i])) continue;
      removed[i] = 1;
      fr.active[i] = 0;
      detail::Splat(fr.model, fr.beads[i], -1.0);
      fresh.push_back(i);
    }
    if (fresh.empty()) break;
    for (std::size_t i = 0; i < n; ++i) {
      if (!fr.active[i]) continue;
      bool close = false;
      for (const std::size_t j : fresh)
        close = close || std::hypot(fr.beads[i].x - fr.beads[j].x, fr.beads[i].y - fr.beads[j].y) <
                             2.0 * (fr.beads[i].profile->outer + fr.beads[j].profile->outer);
      if (close) fr.Fit(i, 1);
    }
  }
  return removed;
}

// Step 5: selection (mask, ROI, margins, partial beads, beads that converged onto one another).
Detections Select(const Frame& fr, const std::vector<Candidate>& c, const std::vector<char>& rejected, const LocateOptions& o,
                  const cv::Rect& area) {
  const std::size_t n = c.size();
  const cv::Size size = fr.n.size();
  const bool partial_beads = o.edge_margin_px < 0;
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < n; ++i)
    if (fr.active[i]) order.push_back(i);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return fr.misfit[a] < fr.misfit[b]; });
  std::vector<std::size_t> kept;
  std::vector<std::uint8_t> partial;
  for (const std::size_t i : order) {
    const ModelBead& b = fr.beads[i];
    const double r = b.profile->radius;
    const double margin = partial_beads ? -r : o.edge_margin_px;
    const cv::Point nearest(std::clamp(static_cast<int>(std::lround(b.x)), 0, size.width - 1),
                            std::clamp(static_cast<int>(std::lround(b.y)), 0, size.height - 1));
    if (b.x < margin || b.y < margin || b.x > size.width - 1 - margin || b.y > size.height - 1 - margin || !area.contains(nearest) ||
        (!o.mask.empty() && o.mask.at<std::uint8_t>(nearest) == 0))
      continue;
    std::uint8_t cut = 0;
    if (partial_beads && (b.x < r || b.y < r || b.x > size.width - 1 - r || b.y > size.height - 1 - r)) {
      if (detail::VisibleFraction(b.x, b.y, r, size) < o.min_visible) continue;
      cut = 1;
    }
    bool duplicate = false;
    for (const std::size_t j : kept)
      duplicate = duplicate || std::hypot(b.x - fr.beads[j].x, b.y - fr.beads[j].y) < 0.6 * (r + fr.beads[j].profile->radius);
    if (duplicate) continue;
    kept.push_back(i);
    partial.push_back(cut);
  }
  std::sort(kept.begin(), kept.end());  // candidate order: by population, then row
  std::vector<std::vector<double>> signals(o.populations.size());
  for (const std::size_t i : kept) signals[c[i].pop].push_back(c[i].signal);
  std::vector<double> median(o.populations.size());
  for (std::size_t p = 0; p < median.size(); ++p) median[p] = Median(signals[p], 1.0);
  Detections out;
  out.Reserve(kept.size());
  for (std::size_t k = 0; k < kept.size(); ++k) {
    const std::size_t i = kept[k];
    out.Add(fr.beads[i].x, fr.beads[i].y, c[i].signal, std::min(1.0, c[i].signal / median[c[i].pop]));
    out.misfit.back() = fr.misfit[i];
    out.population.back() = static_cast<std::uint8_t>(c[i].pop);
  }
  // partial flags follow the misfit order of `kept` before sorting: recompute by position.
  for (std::size_t k = 0; k < out.size(); ++k) {
    const double r = 0.5 * o.populations[out.population[k]].diameter_px;
    const double x = out.x_px[k], y = out.y_px[k];
    out.partial[k] = static_cast<std::uint8_t>(partial_beads && (x < r || y < r || x > size.width - 1 - r || y > size.height - 1 - r));
  }
  for (std::size_t i = 0; i < n; ++i) out.rejected_misfit += rejected[i];
  return out;
}

}  // namespace

Detections LocatePopulations(const cv::Mat& normalised, const LocateOptions& o) {
  const std::vector<Population>& pops = o.populations;
  const cv::Mat& n = normalised;
  const cv::Rect frame_rect(0, 0, n.cols, n.rows);
  const cv::Rect area = o.roi.area() > 0 ? (o.roi & frame_rect) : frame_rect;
  const double s_e = o.edge_sigma_px;
  // 1. Candidates of every population (opaque profiles start with 85 % absorbed).
  std::vector<RadialProfile> profiles;
  for (const Population& p : pops) profiles.push_back(RadialProfile::For(p, s_e, 0.85));
  std::vector<Candidate> c;
  for (std::size_t p = 0; p < pops.size(); ++p) FindCandidates(n, profiles[p], pops[p], static_cast<int>(p), area, &c);
  // Opaque profiles: the absorbed fraction from the median amplitude of the population's candidates.
  std::vector<double> amplitude(c.size()), correlation(c.size());
  for (std::size_t i = 0; i < c.size(); ++i)
    ProjectAndCorrelate(n, profiles[c[i].pop], c[i].x, c[i].y, &amplitude[i], &correlation[i]);
  std::vector<double> typical(pops.size(), 1.0);
  for (std::size_t p = 0; p < pops.size(); ++p) {
    std::vector<double> a;
    for (std::size_t i = 0; i < c.size(); ++i)
      if (c[i].pop == static_cast<int>(p) && correlation[i] > 0.8) a.push_back(amplitude[i]);
    typical[p] = Median(a, 1.0);
    if (pops[p].look == BeadLook::kOpaque) profiles[p] = RadialProfile::For(pops[p], s_e, 1.0 - std::exp(-typical[p]));
  }
  // 2. Conflict groups and their provisional member.
  const std::vector<std::vector<std::size_t>> groups = ConflictGroups(c, pops);
  Frame fr{n, cv::Mat::zeros(n.size(), CV_32F), {}, std::vector<char>(c.size(), 0), std::vector<double>(c.size(), 0.0),
           std::vector<char>(c.size(), 0), {}};
  fr.beads.resize(c.size());
  std::vector<int> pop_of(c.size());
  for (std::size_t i = 0; i < c.size(); ++i) {
    ModelBead& b = fr.beads[i];
    b.x = b.start_x = c[i].x;
    b.y = b.start_y = c[i].y;
    b.profile = &profiles[c[i].pop];
    b.amplitude = amplitude[i];
    pop_of[i] = c[i].pop;
    const double reach = b.profile->outer;
    fr.at_border[i] = b.x < reach || b.y < reach || b.x > n.cols - 1 - reach || b.y > n.rows - 1 - reach;
  }
  fr.initial = fr.beads;
  for (const auto& g : groups) {
    std::size_t best = g[0];
    for (const std::size_t i : g)
      if (correlation[i] > correlation[best]) best = i;
    fr.active[best] = 1;
    detail::Splat(fr.model, fr.beads[best], 1.0);
  }
  // 3. Joint fit and the swap test, twice.
  fr.Sweep();
  for (int pass = 0; pass < 2; ++pass) {
    DecideGroups(fr, groups, c, pops);
    fr.Sweep();
  }
  for (int sweep = 1; sweep < o.fit_sweeps; ++sweep) fr.Sweep();
  // 4. Goodness of fit.
  std::vector<char> rejected(c.size(), 0);
  if (o.max_misfit > 0) {
    std::vector<double> cut;
    rejected = RejectPerPopulation(fr, pop_of, pops.size(), o.max_misfit, o.misfit_factor, &cut);
  }
  return Select(fr, c, rejected, o, area);
}

PopulationLinker::PopulationLinker(const LinkOptions& options, std::size_t populations) {
  for (std::size_t p = 0; p < std::max<std::size_t>(1, populations); ++p) linkers_.push_back(std::make_unique<Linker>(options));
}

Detections PopulationLinker::Push(const Detections& frame) {
  const std::size_t np = linkers_.size();
  std::vector<Detections> parts(np);
  std::vector<std::vector<std::size_t>> rows(np);
  for (std::size_t i = 0; i < frame.size(); ++i) {
    const std::size_t p = frame.population.empty() ? 0 : frame.population[i];
    HOPPER_CHECK(p < np) << "detection of population " << p << " but " << np << " populations";
    parts[p].Add(frame.x_px[i], frame.y_px[i], frame.signal[i], frame.confidence[i]);
    rows[p].push_back(i);
  }
  Detections out = frame;
  out.track_id.assign(frame.size(), -1);
  for (std::size_t p = 0; p < np; ++p) {
    parts[p].frame = frame.frame;
    parts[p].time_s = frame.time_s;
    const Detections linked = linkers_[p]->Push(parts[p]);
    for (std::size_t k = 0; k < rows[p].size(); ++k)
      out.track_id[rows[p][k]] = linked.track_id[k] * static_cast<std::int64_t>(np) + static_cast<std::int64_t>(p);
  }
  return out;
}

LinkStats PopulationLinker::stats() const {
  LinkStats s;
  for (const auto& l : linkers_) {
    const LinkStats& t = l->stats();
    s.frames = t.frames;
    s.links += t.links;
    s.tracks_started += t.tracks_started;
    s.tracks_ended += t.tracks_ended;
    s.gap_links += t.gap_links;
    s.large_components += t.large_components;
  }
  return s;
}

Detections OfPopulation(const Detections& linked, std::uint8_t population) {
  Detections out;
  out.frame = linked.frame;
  out.time_s = linked.time_s;
  for (std::size_t i = 0; i < linked.size(); ++i)
    if (linked.population.empty() ? population == 0 : linked.population[i] == population)
      out.Add(linked.x_px[i], linked.y_px[i], linked.signal[i], linked.confidence[i], linked.track_id[i]);
  return out;
}

void AddPopulationsToFields(const TrackRows& rows, const std::vector<double>& diameters_m, int only, cg::TimeAveragedFields* fields) {
  const bool labelled = rows.population.size() == rows.size();
  auto population = [&](std::size_t i) { return labelled ? static_cast<int>(rows.population[i]) : 0; };
  detail::AddTrackedBeadsToFields(
      rows, [&](std::size_t i) { return only < 0 || population(i) == only; },
      [&](std::size_t i) { return 0.5 * diameters_m.at(static_cast<std::size_t>(population(i))); }, fields);
}

bool MixedFlowOptions::Validate(std::string* why) const {
  if (!kinematic.Validate(why)) return false;
  if (diameters_px.empty() || diameters_px.size() != fractions.size() || diameters_px.size() > 16) {
    *why = fmt::format("mixed flow: {} diameters and {} fractions (expected 1 to 16 of each)", diameters_px.size(), fractions.size());
    return false;
  }
  double sum = 0.0;
  for (std::size_t p = 0; p < diameters_px.size(); ++p) {
    if (!(diameters_px[p] >= 3.0 && diameters_px[p] <= 200.0) || !(fractions[p] > 0.0)) {
      *why = fmt::format("mixed flow population {}: diameter {} px, fraction {} violate 3 <= diameter_px <= 200, fraction > 0", p,
                         diameters_px[p], fractions[p]);
      return false;
    }
    sum += fractions[p];
  }
  return sum > 0.0;
}

MixedFlow::MixedFlow(const MixedFlowOptions& options, std::uint64_t seed) : options_(options) {
  std::string why;
  if (!options_.Validate(&why)) throw InputError(why);
  KinematicOptions& k = options_.kinematic;
  if (k.outlet_centre_px < 0) k.outlet_centre_px = 0.5 * (k.width_px - 1);
  if (k.outlet_half_width_px <= 0) k.outlet_half_width_px = 0.35 * k.width_px;
  const double d_max = *std::max_element(options_.diameters_px.begin(), options_.diameters_px.end());
  spacing_ = d_max * (1.0 + k.gap);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::discrete_distribution<int> pick(options_.fractions.begin(), options_.fractions.end());
  const double x_first = -0.5 * d_max + uniform(rng) * spacing_;
  // A chain's sequence repeats after at least the frame height plus two beads of each side.
  const double length = k.height_px + 4.0 * d_max;
  for (double x = x_first; x <= k.width_px - 1 + 0.5 * d_max; x += spacing_) {
    x_.push_back(x);
    const double u = (x - k.outlet_centre_px) / k.outlet_half_width_px;
    speed_.push_back(k.v_far_px_frame + (k.v_outlet_px_frame - k.v_far_px_frame) * std::sqrt(std::max(0.0, 1.0 - u * u)));
    phase_.push_back(uniform(rng) * spacing_);
    Chain chain;
    double offset = 0.0;
    do {
      const int p = pick(rng);
      if (!chain.population.empty())
        offset += 0.5 * (options_.diameters_px[chain.population.back()] + options_.diameters_px[p]) * (1.0 + k.gap);
      chain.population.push_back(static_cast<std::uint8_t>(p));
      chain.offset.push_back(offset);
    } while (offset < length);
    chain.period = offset + 0.5 * (options_.diameters_px[chain.population.back()] + options_.diameters_px[chain.population.front()]) * (1.0 + k.gap);
    chains_.push_back(std::move(chain));
  }
}

MixedTruth MixedFlow::At(double t) const {
  MixedTruth out;
  out.beads.frame = static_cast<std::int64_t>(std::llround(t));
  const KinematicOptions& k = options_.kinematic;
  const double d_max = spacing_ / (1.0 + k.gap);
  const double y_lo = -d_max, y_hi = k.height_px - 1 + d_max;
  for (std::size_t c = 0; c < chains_.size(); ++c) {
    const Chain& chain = chains_[c];
    const double base = phase_[c] + speed_[c] * t;  // y of bead 0 of cycle 0; bead j of cycle m at base - m period - offset_j
    const long m_lo = static_cast<long>(std::floor((base - y_hi - chain.offset.back()) / chain.period));
    const long m_hi = static_cast<long>(std::ceil((base - y_lo) / chain.period));
    for (long m = m_lo; m <= m_hi; ++m)
      for (std::size_t j = 0; j < chain.offset.size(); ++j) {
        const double y = base - m * chain.period - chain.offset[j];
        if (y < y_lo || y > y_hi) continue;
        const long index = m * static_cast<long>(chain.offset.size()) + static_cast<long>(j);
        out.beads.id.push_back(static_cast<std::int64_t>(c) * 100000000LL + (index + 50000000L));
        out.beads.x_px.push_back(x_[c]);
        out.beads.y_px.push_back(y);
        out.beads.vx_px_frame.push_back(0.0);
        out.beads.vy_px_frame.push_back(speed_[c]);
        out.population.push_back(chain.population[j]);
        out.diameter_px.push_back(options_.diameters_px[chain.population[j]]);
      }
  }
  return out;
}

std::vector<double> MixedFlow::FlowRatePerFrame(double x0_px, double x1_px) const {
  std::vector<double> q(options_.diameters_px.size(), 0.0);
  for (std::size_t c = 0; c < chains_.size(); ++c) {
    if (x_[c] < x0_px || x_[c] > x1_px) continue;
    const Chain& chain = chains_[c];
    for (const std::uint8_t p : chain.population) q[p] += speed_[c] / chain.period;
  }
  return q;
}

cv::Mat RenderMixed(const MixedTruth& truth, const std::vector<std::uint8_t>& glass, cv::Size size, const RenderOptions& options,
                    std::mt19937_64& rng) {
  std::vector<std::uint8_t> lens(truth.population.size());
  for (std::size_t i = 0; i < lens.size(); ++i) lens[i] = glass.at(truth.population[i]);
  return RenderPositions(truth.beads.x_px, truth.beads.y_px, truth.diameter_px, lens, size, options, rng);
}

}  // namespace hopper::video
