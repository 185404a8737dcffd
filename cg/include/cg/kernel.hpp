// Coarse-graining kernels W in 2D (over the plane) and 1D (along x, for the X geometry).
// Each integrates to exactly 1 over its support (the tests check it numerically).
//
//   Lucy (cutoff c), q = r / c < 1:
//     2D: W(r) = 5 / (pi c^2) (1 + 3q)(1 - q)^3          (Lucy 1977; MercuryCG LucyFunction)
//     1D: W(x) = 5 / (4 c)    (1 + 3q)(1 - q)^3,  q = |x| / c
//   Gauss (width w, cut off at 3w and renormalised over the truncated support):
//     2D: W(r) = exp(-r^2 / 2w^2) / (2 pi w^2 (1 - exp(-9/2)))
//     1D: W(x) = exp(-x^2 / 2w^2) / (sqrt(2 pi) w erf(3 / sqrt 2))
// Units: 1/m^2 (2D), 1/m (1D). For the same resolution take c ~ 2-3 w; MercuryCG's habit of
// c = 2 w gives kernels of equal standard deviation within about 10 %.
//
//   hopper::cg::Kernel k(hopper::cg::KernelType::kLucy, 4e-3);
//   double w = k.W2(dx, dy);      // 1/m^2, zero beyond k.cutoff_m()
#pragma once

#include "cg/coarse_graining.hpp"

namespace hopper::cg {

class Kernel {
 public:
  Kernel(KernelType type, double width_m);
  // Radius beyond which W = 0: c for Lucy, 3 w for Gauss.
  double cutoff_m() const { return cutoff_m_; }
  KernelType type() const { return type_; }
  // 2D kernel at the offset (dx, dy) [1/m^2].
  double W2(double dx_m, double dy_m) const;
  // 1D kernel at the offset dx [1/m].
  double W1(double dx_m) const;

 private:
  KernelType type_;
  double width_m_;
  double cutoff_m_;
  double norm2_;  // prefactors
  double norm1_;
  double inv_two_w2_;
};

}  // namespace hopper::cg
