// Coarse-graining of 2D grain data into continuum fields (MercuryCG style; Weinhart et al.,
// Granular Matter 14 (2012) 289; Goldhirsch, Granular Matter 12 (2010) 239).
//
// Three independent choices: the kernel W (Lucy or Gauss, cg/kernel.hpp), the
// averaging geometry (full 2D grid XY, or a 1D profile along x in a horizontal band X) and the
// field set below; time averaging is the wrapper TimeAveragedFields. Everything is SI.
//
// Fields at a point r (sums over grains i and contacts c; W integrates to 1 over the plane):
//   density            rho(r)  = sum_i m_i W(r - r_i)                       [kg/m^2]
//   packing fraction   phi(r)  = sum_i pi r_i^2 W(r - r_i)                  [1]  (bead cross-sections)
//   momentum density   p(r)    = sum_i m_i v_i W(r - r_i)                   [kg/(m s)]
//   velocity           V(r)    = p(r) / rho(r)  (momentum-weighted, not an unweighted mean) [m/s]
//   kinetic stress     sk(r)   = sum_i m_i v_i (x) v_i W(r - r_i) - rho V (x) V     [N/m = Pa m]
//   contact stress     sc(r)   = sum_c f_c (x) b_c  int_0^1 W(r - r_i + s b_c) ds   [N/m = Pa m]
//   contact force      F(r)    = sum_c |f_c| W(r - r_c) / sum_c W(r - r_c)          [N]
// with f_c the force on grain i and b_c its branch vector (b = r_i - r_j for a grain pair,
// b = r_i - r_contact for a wall); stresses are positive in compression. The contact stress uses
// the exact line integral along the branch vector (Goldhirsch 2010, eq. 21), evaluated by
// Gauss-Legendre quadrature, not the point approximation at the contact. In the X geometry the
// kernel is the 1D kernel in x and a grain (or quadrature point) counts when its y lies in the
// band [y0, y0 + dy), divided by the band height dy, i.e. the field averaged over the band.
//
// Time averaging (steady state): rho, phi, p, sc and the kinetic stress of each snapshot are
// averaged over snapshots; V = <p>/<rho> and F = <sum |f| W>/<sum W> are ratios of the averages
// (MercuryCG's convention). The standard error of every field is that of the mean over blocks
// of `block_snapshots` consecutive snapshots (block averaging against correlation; 1 = each
// snapshot is independent); ratios use the delta method, se(a/b) = sd(a_k - (a/b) b_k)/(b sqrt(n)).
// With fewer than 2 complete blocks the standard errors are NaN. Where the denominator is zero
// (no grains, no contacts) V and F are 0 with standard error NaN.
//
//   hopper::cg::Options o;
//   o.grid = {0.0, 0.0, 1e-3, 1e-3, 78, 450};   // 1 mm cells over a 78 mm x 450 mm hopper
//   o.kernel = hopper::cg::KernelType::kLucy; o.width_m = 4e-3;
//   hopper::cg::TimeAveragedFields avg(o);      // InputError if o is not valid
//   for (each saved step) avg.Add(particles, &contacts);   // plain array views, SI
//   hopper::cg::Fields f = avg.Result();
//   hopper::cg::WriteFields(h5.id(), "/fields", f);
#pragma once

#include <hdf5.h>

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace hopper::cg {

// A regular grid; cell centres at x0 + (i + 0.5) dx, y0 + (j + 0.5) dy. For the X geometry
// ny = 1 and [y0, y0 + dy) is the band.
struct Grid {
  double x0_m = 0.0, y0_m = 0.0, dx_m = 1e-3, dy_m = 1e-3;
  int nx = 0, ny = 0;
  double XCentre_m(int ix) const { return x0_m + (ix + 0.5) * dx_m; }
  double YCentre_m(int iy) const { return y0_m + (iy + 0.5) * dy_m; }
  std::size_t cells() const { return static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny); }
};

enum class KernelType { kLucy, kGauss };
// "lucy" / "gauss".
bool ParseKernelType(std::string_view text, KernelType* kernel);
const char* ToString(KernelType kernel);

enum class Geometry { kXY, kX };
// "xy" / "x".
bool ParseGeometry(std::string_view text, Geometry* geometry);
const char* ToString(Geometry geometry);

struct Options {
  Grid grid;
  Geometry geometry = Geometry::kXY;
  KernelType kernel = KernelType::kLucy;
  double width_m = 0.0;      // Lucy: cutoff radius c; Gauss: standard width w (cutoff 3 w)
  int block_snapshots = 1;   // snapshots per block for the standard errors
  // Messages name the option, the value and the rule: "cg.width_m = -1 violates width_m > 0".
  bool Validate(std::string* why) const;
};

// Views on grain arrays (structure of arrays, index i is one grain in every array); SI.
struct Particles {
  const double* x_m = nullptr;
  const double* y_m = nullptr;
  const double* vx_m_s = nullptr;
  const double* vy_m_s = nullptr;
  const double* radius_m = nullptr;
  const double* mass_kg = nullptr;
  std::size_t n = 0;
};

// Views on contacts, one entry per contact (a pair i-j once, not twice; a grain-wall contact
// once). (xi, yi): centre of grain i, where the branch starts; (x, y): the contact point, where
// the contact force magnitude is located; f: force on grain i [N]; b: branch vector, r_i - r_j
// for a pair, r_i - r_contact for a wall [m]. The stress line runs from r_i to r_i - b.
struct Contacts {
  const double* x_m = nullptr;
  const double* y_m = nullptr;
  const double* xi_m = nullptr;
  const double* yi_m = nullptr;
  const double* fx_N = nullptr;
  const double* fy_N = nullptr;
  const double* bx_m = nullptr;
  const double* by_m = nullptr;
  std::size_t n = 0;
};

// Time-averaged fields; every array is row-major [iy * nx + ix] with a `_se` twin holding the
// standard error of the mean over blocks (NaN with fewer than 2 blocks).
struct Fields {
  Grid grid;
  Geometry geometry = Geometry::kXY;
  KernelType kernel = KernelType::kLucy;
  double width_m = 0.0;
  int snapshots = 0;
  int blocks = 0;  // complete blocks behind the standard errors
  std::vector<double> density_kg_m2, density_kg_m2_se;
  std::vector<double> packing_fraction, packing_fraction_se;
  std::vector<double> vx_m_s, vx_m_s_se, vy_m_s, vy_m_s_se;
  std::vector<double> kinetic_stress_xx_N_m, kinetic_stress_xx_N_m_se;
  std::vector<double> kinetic_stress_xy_N_m, kinetic_stress_xy_N_m_se;
  std::vector<double> kinetic_stress_yy_N_m, kinetic_stress_yy_N_m_se;
  std::vector<double> contact_stress_xx_N_m, contact_stress_xx_N_m_se;
  std::vector<double> contact_stress_xy_N_m, contact_stress_xy_N_m_se;
  std::vector<double> contact_stress_yx_N_m, contact_stress_yx_N_m_se;
  std::vector<double> contact_stress_yy_N_m, contact_stress_yy_N_m_se;
  std::vector<double> contact_force_N, contact_force_N_se;
  std::size_t Index(int ix, int iy) const { return static_cast<std::size_t>(iy) * grid.nx + ix; }
};

// Accumulates snapshots and reports their time average with standard errors.
class TimeAveragedFields {
 public:
  // Throws InputError when !options.Validate().
  explicit TimeAveragedFields(const Options& options);
  // One snapshot; `contacts` may be null (tracked grains: no contact fields).
  void Add(const Particles& particles, const Contacts* contacts);
  Fields Result() const;
  int snapshots() const { return snapshots_; }
  const Options& options() const { return options_; }
  // The accumulated sums, for checkpoints of long runs: SetState(state()) on an object of the
  // same options continues the average exactly.
  struct State {
    int snapshots = 0, in_block = 0, blocks = 0;
    std::vector<double> total, block, sum_b, sum_bb, sum_cross;
  };
  State state() const { return {snapshots_, in_block_, blocks_, total_, block_, sum_b_, sum_bb_, sum_cross_}; }
  // False (nothing changed) when the array sizes do not match this object's grid.
  bool SetState(const State& s) {
    if (s.total.size() != total_.size() || s.block.size() != block_.size() || s.sum_b.size() != sum_b_.size() ||
        s.sum_bb.size() != sum_bb_.size() || s.sum_cross.size() != sum_cross_.size())
      return false;
    snapshots_ = s.snapshots, in_block_ = s.in_block, blocks_ = s.blocks;
    total_ = s.total, block_ = s.block, sum_b_ = s.sum_b, sum_bb_ = s.sum_bb, sum_cross_ = s.sum_cross;
    return true;
  }

 private:
  void CloseBlock();
  Options options_;
  int snapshots_ = 0;
  int in_block_ = 0;
  int blocks_ = 0;
  std::vector<double> total_;      // [quantity][cell], sums over all snapshots
  std::vector<double> block_;      // [quantity][cell], sums over the current block
  std::vector<double> sum_b_;      // [quantity][cell], sums of block means
  std::vector<double> sum_bb_;     // [quantity][cell], sums of squared block means
  std::vector<double> sum_cross_;  // [pair][cell], sums of products of block means for the ratios
  std::vector<double> scratch_;    // [quantity][cell], one snapshot
};

// Fields of a single snapshot (same as a TimeAveragedFields with one Add; standard errors NaN).
Fields CoarseGrain(const Options& options, const Particles& particles, const Contacts* contacts);

// HDF5 layout under `group` (created with parents): attributes kernel, geometry, width_m,
// snapshots, blocks, x0_m, y0_m, dx_m, dy_m; datasets x_m [nx] and y_m [ny] (cell centres)
// and every field of Fields by its member name, shape [ny, nx], with a "unit" attribute.
void WriteFields(hid_t file, const std::string& group, const Fields& fields);
// Reads what WriteFields wrote; InputError naming the group/dataset on a missing or mis-shaped one.
Fields ReadFields(hid_t file, const std::string& group);

}  // namespace hopper::cg
