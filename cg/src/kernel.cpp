// Lucy and truncated Gauss kernels in 1D and 2D; formulas and normalisation in cg/kernel.hpp.
#include "cg/kernel.hpp"

#include <cmath>

#include "core/error.hpp"
#include "core/units.hpp"

namespace hopper::cg {

Kernel::Kernel(KernelType type, double width_m) : type_(type), width_m_(width_m) {
  HOPPER_CHECK(width_m > 0 && std::isfinite(width_m)) << "kernel width " << width_m;
  if (type_ == KernelType::kLucy) {
    cutoff_m_ = width_m;
    norm2_ = 5.0 / (kPi * width_m * width_m);
    norm1_ = 5.0 / (4.0 * width_m);
    inv_two_w2_ = 0.0;
  } else {
    cutoff_m_ = 3.0 * width_m;
    // Renormalised over the truncated disc (r < 3w) and the truncated line (|x| < 3w).
    norm2_ = 1.0 / (2.0 * kPi * width_m * width_m * (1.0 - std::exp(-4.5)));
    norm1_ = 1.0 / (std::sqrt(2.0 * kPi) * width_m * std::erf(3.0 / std::sqrt(2.0)));
    inv_two_w2_ = 1.0 / (2.0 * width_m * width_m);
  }
}

double Kernel::W2(double dx_m, double dy_m) const {
  const double r2 = dx_m * dx_m + dy_m * dy_m;
  if (r2 >= cutoff_m_ * cutoff_m_) return 0.0;
  if (type_ == KernelType::kLucy) {
    const double q = std::sqrt(r2) / cutoff_m_;
    const double a = 1.0 - q;
    return norm2_ * (1.0 + 3.0 * q) * a * a * a;
  }
  return norm2_ * std::exp(-r2 * inv_two_w2_);
}

double Kernel::W1(double dx_m) const {
  const double r = std::fabs(dx_m);
  if (r >= cutoff_m_) return 0.0;
  if (type_ == KernelType::kLucy) {
    const double q = r / cutoff_m_;
    const double a = 1.0 - q;
    return norm1_ * (1.0 + 3.0 * q) * a * a * a;
  }
  return norm1_ * std::exp(-dx_m * dx_m * inv_two_w2_);
}

}  // namespace hopper::cg
