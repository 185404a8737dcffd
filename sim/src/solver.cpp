// The 2D DEM engine (see sim/solver.hpp for the equations and the usage).
//
// Layout of the hot data (all flat arrays, no allocation inside a step):
//   - half Verlet list in CSR form: pairs of grain i are pair_j[pair_start[i] .. pair_start[i+1]),
//     every j > i, with pair_i the i of each pair and the tangential spring in pair_spring at the
//     same position;
//   - wall candidates per grain in CSR form (wall_start, wall_index, wall_spring);
//   - blocks of kBlockGrains grains (fixed by the grain order, not by the threads); a block's
//     forces on partners inside it are written directly, those on partners beyond it into the
//     block's spill, added to those grains in block order. Every grain's force is so summed in
//     an order fixed by the blocks: bit-identical results on any number of threads;
//   - threads own contiguous runs of whole blocks (chunks balanced by work).
// A step on each thread: kick + drift of the own chunk | barrier | rebuild by thread 0 if needed
// (two more barriers) | per block of 256 grains: pass A (the branch-free law on every listed pair,
// sim/src/pair_forces.hpp, into the thread's L1-resident block buffers) and pass B (scatter,
// walls, plate; then the spills of lower blocks and the second half kick of the block's grains
// that no lower thread's block reaches) | barrier | spills into the remaining grains + their half
// kicks (ForcesOnChunk and its phases). Steps(n) runs n such steps in
// one OpenMP parallel region; after each, thread 0 alone checks the results and runs the
// observers between two barriers (StepBarrier: a spinning barrier, see there why).
// A pair spring is a scalar along t = (−n_y, n_x), n from j to i. Swapping the roles of i and j
// flips both n and t, and the relative tangential velocity (v_i − v_j)·t − r_i ω_i − r_j ω_j, the
// spring and F_t along t are unchanged: the spring needs no orientation. Across a rebuild springs
// are keyed by (lower id, higher id), so that sorting the grains (which may swap i and j) keeps them.
#include "sim/solver.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <limits>
#include <thread>
#include <tuple>
#include <type_traits>
#include <utility>
#include <variant>

#include <fmt/format.h>
#include <omp.h>

#include "core/error.hpp"
#include "core/log.hpp"
#include "pair_forces.hpp"

namespace hopper::sim {

const char* ToString(StepCode code) {
  switch (code) {
    case StepCode::kOk: return "ok";
    case StepCode::kNonFinite: return "non_finite";
    case StepCode::kExcessiveOverlap: return "excessive_overlap";
    case StepCode::kEscaped: return "escaped";
    case StepCode::kStopped: return "stopped";
  }
  return "unknown";
}

bool SolverOptions::Validate(std::string* why) const {
  auto fail = [&](std::string s) {
    *why = std::move(s);
    return false;
  };
  if (!(time_step_s > 0.0) || !std::isfinite(time_step_s))
    return fail(fmt::format("time_step_s = {} violates 0 < dt < inf", time_step_s));
  if (!std::isfinite(gravity_x_m_s2) || !std::isfinite(gravity_y_m_s2))
    return fail(fmt::format("gravity = ({}, {}) m/s^2 must be finite", gravity_x_m_s2, gravity_y_m_s2));
  ContactModelKind kind;
  if (!ParseContactModel(contact_model, &kind))
    return fail(fmt::format("contact_model = \"{}\" is not one of: {}", contact_model, ContactModelNames()));
  if (!ValidateMaterial(grain_material, "grain_material", why)) return false;
  if (!ValidateMaterial(wall_material, "wall_material", why)) return false;
  if (!ValidateContact(restitution, friction, "grain-grain", why)) return false;
  if (!ValidateContact(wall_restitution, wall_friction, "grain-wall", why)) return false;
  if (kind == ContactModelKind::kHertzFrictionless && (friction != 0.0 || wall_friction != 0.0))
    return fail(fmt::format("contact_model = \"hertz_frictionless\" needs friction = 0 and wall_friction = 0 "
                            "(got {} and {})",
                            friction, wall_friction));
  if (plate.enabled) {
    if (!(plate.mu_p >= 0.0) || !std::isfinite(plate.mu_p))
      return fail(fmt::format("plate.mu_p = {} violates 0 <= mu_p < inf", plate.mu_p));
    if (!(plate.normal_accel_m_s2 >= 0.0) || !std::isfinite(plate.normal_accel_m_s2))
      return fail(fmt::format("plate.normal_accel_m_s2 = {} violates >= 0", plate.normal_accel_m_s2));
    if (!(plate.spring_period_steps >= 10.0))
      return fail(fmt::format("plate.spring_period_steps = {} violates >= 10 (stability of the anchor spring)",
                              plate.spring_period_steps));
  }
  if (!(skin_m >= 0.0) || !std::isfinite(skin_m)) return fail(fmt::format("skin_m = {} violates >= 0", skin_m));
  if (threads < 1) return fail(fmt::format("threads = {} violates threads >= 1", threads));
  if (!(domain.x_min_m < domain.x_max_m) || !(domain.y_min_m < domain.y_max_m))
    return fail(fmt::format("domain = [{}, {}] x [{}, {}] m is empty", domain.x_min_m, domain.x_max_m,
                            domain.y_min_m, domain.y_max_m));
  if (!(max_overlap_fraction > 0.0 && max_overlap_fraction <= 1.0))
    return fail(fmt::format("max_overlap_fraction = {} violates 0 < f <= 1", max_overlap_fraction));
  if (!(impact_speed_m_s > 0.0) || !std::isfinite(impact_speed_m_s))
    return fail(fmt::format("impact_speed_m_s = {} violates > 0", impact_speed_m_s));
  return true;
}

namespace {

// The registered laws as a variant (model_registry.hpp), selected once per run.
template <typename Tuple>
struct VariantOf;
template <typename... Laws>
struct VariantOf<std::tuple<Laws...>> {
  using type = std::variant<Laws...>;
};
using ContactLaw = VariantOf<ContactLaws>::type;
ContactLaw MakeContactLaw(ContactModelKind kind) {
  return VisitContactLaw(kind, [](auto law) { return ContactLaw(law); });
}

template <bool B>
using Flag = std::integral_constant<bool, B>;
using FlagVariant = std::variant<Flag<false>, Flag<true>>;
FlagVariant ToFlag(bool b) { return b ? FlagVariant(Flag<true>{}) : FlagVariant(Flag<false>{}); }

inline std::uint64_t PairKey(std::uint32_t a, std::uint32_t b) {
  return a < b ? (std::uint64_t{a} << 32) | b : (std::uint64_t{b} << 32) | a;
}
inline std::uint64_t WallKey(std::uint32_t id, std::uint32_t wall) { return (std::uint64_t{id} << 32) | wall; }

struct KeyValue {
  std::uint64_t key;
  double value;
  bool operator<(const KeyValue& o) const { return key < o.key; }
};

double LookUp(const std::vector<KeyValue>& table, std::uint64_t key) {
  auto it = std::lower_bound(table.begin(), table.end(), KeyValue{key, 0.0});
  return (it != table.end() && it->key == key) ? it->value : 0.0;
}

// Grains per block of the force pass: pass A on the pairs of the block, then pass B on its grains,
// so the per-pair results (4 doubles per pair, ≈ 30 kB per block) stay in the L1 cache.
constexpr std::size_t kBlockGrains = 256;

// First problem found by one thread (lowest index wins inside a thread; threads merged in order).
struct Problem {
  std::size_t index = std::numeric_limits<std::size_t>::max();
  double value = 0.0;
};


// The barrier between the phases of a step (sense reversal by a generation counter). Measured on
// the benchmark machine (AMD EPYC, 2 cores, GCC 12 libgomp): `omp barrier` 1.40 µs per crossing,
// this one 0.19 µs, with two or four crossings per step of about 100 µs. A waiting thread spins
// for a few microseconds, then yields its core at every check, so that more threads than free
// cores (a shared machine) slow down instead of stalling.
class StepBarrier {
 public:
  void Wait(int threads) {
    const unsigned generation = generation_.load(std::memory_order_acquire);
    if (count_.fetch_add(1, std::memory_order_acq_rel) == threads - 1) {
      count_.store(0, std::memory_order_relaxed);
      generation_.store(generation + 1, std::memory_order_release);
      return;
    }
    for (int spin = 0; generation_.load(std::memory_order_acquire) == generation; ++spin) {
      if (spin < kSpins) {
#if defined(__x86_64__) || defined(__i386__)
        __builtin_ia32_pause();
#endif
      } else {
        std::this_thread::yield();
      }
    }
  }

 private:
  static constexpr int kSpins = 20000;
  alignas(64) std::atomic<int> count_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

// Runs job(t) for t = 0 .. threads − 1, one OpenMP thread each, and returns when all have
// finished; Solver::Barrier() inside the job is a StepBarrier crossing of this team.
template <typename Job>
void RunOnThreads(int threads, Job& job) {
  if (threads == 1) {
    job(0);
    return;
  }
#pragma omp parallel num_threads(threads)
  job(omp_get_thread_num());
}

}  // namespace

struct Solver::Impl {
  ContactLaw law;
  bool tangential = true;    // the law has a tangential force (and so rotation and history)
  bool simd_pairs = false;   // pass A in SIMD batches (PairForces<SimdPairs>)
  HertzMindlinParams grain_grain, grain_wall;
  bool mono = true;          // one radius and one mass for every grain
  double mono_r_star = 0.0, mono_m_star = 0.0;
  double skin = 0.0;
  double plate_omega = 0.0;  // anchor-spring angular frequency ω_p (rad/s)
  double plate_mu_g = 0.0;   // μ_p g_n (m/s²)

  // Neighbour data.
  std::vector<std::uint32_t> pair_start, pair_i, pair_j;
  std::vector<double> pair_spring;
  std::vector<double> inv_radius;                  // 1/r per grain (overlap fraction)
  std::vector<std::uint32_t> wall_start, wall_index;
  std::vector<double> wall_spring;
  std::vector<double> x_ref, y_ref;         // positions at the last rebuild
  std::vector<double> anchor_x, anchor_y;   // plate-friction anchor springs
  std::vector<std::uint8_t> moved;          // grains re-injected since the last rebuild
  bool need_rebuild = true;

  // Blocks of kBlockGrains grains, b = [b·kBlockGrains, (b+1)·kBlockGrains), the same for every
  // thread count. Block b's forces on partners beyond it, grains [end of b, spill_end[b]), go to
  // its spill at spill[spill_offset[b]] (fx, fy, torque: three arrays of that length), added to
  // those grains in block order; first_reach[c] is the lowest block whose spill reaches block c.
  std::vector<std::size_t> spill_end, spill_offset, first_reach;
  std::vector<double> spill;
  // Threads own whole blocks: grains [chunk[t], chunk[t+1]); those below kick_from[t] are reached
  // by lower threads' spills (added after a barrier).
  int threads = 1;
  std::vector<std::size_t> chunk, kick_from;
  // Per thread, the pass-A results of one block of grains (L1-resident): for each of its pairs the
  // force on i (x, y), F_t and the overlap r_i + r_j − |x_i − x_j| (negative: apart).
  std::vector<std::vector<double>> block_pairs;
  std::size_t block_capacity = 0;            // largest number of pairs in one block
  std::vector<std::vector<ContactRecord>> records;
  std::vector<double> thread_max_overlap, thread_max_fraction;
  std::vector<Problem> thread_overlap_problem, thread_position_problem;
  std::vector<double> thread_max_disp2;
  StepBarrier barrier;

  // Scratch for rebuilds.
  std::vector<std::uint32_t> cell_of, cell_start, cell_items, order;
  std::vector<KeyValue> old_pairs, old_walls;
  bool record_next = false;
};

Solver::Solver(World world, SolverOptions options)
    : options_(std::move(options)), particles_(std::move(world.particles)), walls_(std::move(world.walls)),
      impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options_.Validate(&why)) throw InputError("solver options: " + why);
  const std::size_t n = particles_.size();
  Particles& p = particles_;
  for (auto* v : {&p.y_m, &p.vx_m_s, &p.vy_m_s, &p.omega_rad_s, &p.fx_N, &p.fy_N, &p.torque_N_m, &p.radius_m,
                  &p.mass_kg, &p.inv_mass, &p.inertia_kg_m2, &p.inv_inertia})
    if (v->size() != n) throw InputError(fmt::format("particles: arrays of unequal length ({} vs {})", v->size(), n));
  if (p.id.size() != n) throw InputError("particles: id array of unequal length");
  double r_min = std::numeric_limits<double>::infinity(), r_max = 0.0, m_min = r_min;
  for (std::size_t i = 0; i < n; ++i) {
    if (!(p.radius_m[i] > 0.0) || !(p.mass_kg[i] > 0.0))
      throw InputError(fmt::format("grain {}: radius_m = {} and mass_kg = {} must be > 0", p.id[i], p.radius_m[i],
                                   p.mass_kg[i]));
    const Box& b = options_.domain;
    if (!(p.x_m[i] >= b.x_min_m && p.x_m[i] <= b.x_max_m && p.y_m[i] >= b.y_min_m && p.y_m[i] <= b.y_max_m))
      throw InputError(fmt::format("grain {}: position ({}, {}) m is outside the domain [{}, {}] x [{}, {}] m",
                                   p.id[i], p.x_m[i], p.y_m[i], b.x_min_m, b.x_max_m, b.y_min_m, b.y_max_m));
    if (!std::isfinite(p.vx_m_s[i]) || !std::isfinite(p.vy_m_s[i]) || !std::isfinite(p.omega_rad_s[i]))
      throw InputError(fmt::format("grain {}: velocity is not finite", p.id[i]));
    r_min = std::min(r_min, p.radius_m[i]);
    r_max = std::max(r_max, p.radius_m[i]);
    m_min = std::min(m_min, p.mass_kg[i]);
  }
  for (std::size_t w = 0; w < walls_.size(); ++w) {
    const Wall& s = walls_[w];
    if (!std::isfinite(s.x0_m) || !std::isfinite(s.y0_m) || !std::isfinite(s.x1_m) || !std::isfinite(s.y1_m))
      throw InputError(fmt::format("wall {}: end points must be finite", w));
  }
  ContactModelKind requested = ContactModelKind::kHertzMindlin;
  ParseContactModel(options_.contact_model, &requested);
  model_ = EffectiveContactModel(requested, options_.friction, options_.wall_friction);
  Impl& m = *impl_;
  m.grain_grain = FromMaterials(options_.grain_material, options_.grain_material, options_.restitution,
                                options_.friction, options_.restitution_mapping);
  m.grain_wall = FromMaterials(options_.grain_material, options_.wall_material, options_.wall_restitution,
                               options_.wall_friction, options_.restitution_mapping);
  m.law = MakeContactLaw(model_);
  m.tangential = std::visit([](auto law) { return decltype(law)::kTangential; }, m.law);
  m.simd_pairs = options_.pair_pass == PairPass::kSimd ||
                 (options_.pair_pass == PairPass::kAuto && kSimdPairsByDefault);
  m.mono = n > 0;
  for (std::size_t i = 1; i < n; ++i)
    if (p.radius_m[i] != p.radius_m[0] || p.mass_kg[i] != p.mass_kg[0]) m.mono = false;
  if (m.mono) {
    m.mono_r_star = 0.5 * p.radius_m[0];
    m.mono_m_star = 0.5 * p.mass_kg[0];
  }
  m.skin = options_.skin_m > 0.0 ? options_.skin_m : 0.2 * r_max;
  if (options_.plate.enabled) {
    m.plate_omega = 2.0 * 3.14159265358979323846 / (options_.plate.spring_period_steps * options_.time_step_s);
    m.plate_mu_g = options_.plate.mu_p * options_.plate.normal_accel_m_s2;
  }
  m.threads = options_.threads;
  m.anchor_x.assign(n, 0.0);
  m.anchor_y.assign(n, 0.0);
  m.moved.assign(n, 0);

  // Time-step rule (material.hpp): grain–grain at the smallest grains, and grain–wall (R* = r, m* = m).
  if (n > 0) {
    const double v = options_.impact_speed_m_s;
    stable_dt_s_ = StableTimeStep_s(m.grain_grain, walls_.empty() ? nullptr : &m.grain_wall, r_min, m_min, v,
                                    m.tangential);
    if (options_.time_step_s > stable_dt_s_) {
      const std::string msg = fmt::format(
          "time_step_s = {:.4g} exceeds the stable bound {:.4g} s (the Hertz contact time at impact speed {} m/s "
          "divided by {}, or for heavy damping the damped-oscillator stability limit; grain radius {} m, "
          "restitution {})",
          options_.time_step_s, stable_dt_s_, v, kStepsPerContact, r_min, options_.restitution);
      if (!options_.allow_large_time_step) throw InputError(msg + "; lower the time step or allow it explicitly");
      LogWarning("{} (allowed by the caller)", msg);
    }
  }
}

Solver::~Solver() = default;

void Solver::AddObserver(Observer* observer) {
  HOPPER_CHECK(observer != nullptr);
  observers_.push_back(observer);
}

void Solver::Start() {
  if (started_) return;
  started_ = true;
  EnsureNeighbours();
  ComputeForces(/*half_kick=*/false);
  for (Observer* o : observers_) o->OnStart(*this);
}

void Solver::Finish() {
  if (finished_) return;
  finished_ = true;
  for (Observer* o : observers_) o->OnFinish(*this);
}

void Solver::RequestStop(const std::string& reason) {
  stop_requested_ = true;
  stop_reason_ = reason;
}

void Solver::RequestContacts() { impl_->record_next = true; }

void Solver::MoveGrain(std::size_t index, double x, double y, double vx, double vy) {
  HOPPER_CHECK(index < particles_.size()) << "index " << index;
  Particles& p = particles_;
  p.x_m[index] = x;
  p.y_m[index] = y;
  p.vx_m_s[index] = vx;
  p.vy_m_s[index] = vy;
  p.omega_rad_s[index] = 0.0;
  p.fx_N[index] = 0.0;
  p.fy_N[index] = 0.0;
  p.torque_N_m[index] = 0.0;
  impl_->anchor_x[index] = 0.0;
  impl_->anchor_y[index] = 0.0;
  impl_->moved[index] = 1;
  impl_->need_rebuild = true;
}

std::size_t Solver::IndexOfId(std::uint32_t id) const {
  for (std::size_t i = 0; i < particles_.size(); ++i)
    if (particles_.id[i] == id) return i;
  return particles_.size();
}

double Solver::TangentialSpring_m(std::uint32_t id_a, std::uint32_t id_b) const {
  const std::size_t a = IndexOfId(id_a), b = IndexOfId(id_b);
  if (a >= particles_.size() || b >= particles_.size() || impl_->pair_start.empty()) return 0.0;
  const std::size_t i = std::min(a, b), j = std::max(a, b);
  for (std::uint32_t k = impl_->pair_start[i]; k < impl_->pair_start[i + 1]; ++k)
    if (impl_->pair_j[k] == j) return impl_->pair_spring[k];
  return 0.0;
}

double Solver::WallTangentialSpring_m(std::uint32_t id, int wall) const {
  const std::size_t i = IndexOfId(id);
  if (i >= particles_.size() || impl_->wall_start.empty()) return 0.0;
  for (std::uint32_t k = impl_->wall_start[i]; k < impl_->wall_start[i + 1]; ++k)
    if (impl_->wall_index[k] == static_cast<std::uint32_t>(wall)) return impl_->wall_spring[k];
  return 0.0;
}

std::vector<int> Solver::ContactsPerGrain() const {
  const Particles& p = particles_;
  std::vector<int> count(p.size(), 0);
  const Impl& m = *impl_;
  if (m.pair_start.size() != p.size() + 1) return count;
  for (std::size_t i = 0; i < p.size(); ++i) {
    for (std::uint32_t k = m.pair_start[i]; k < m.pair_start[i + 1]; ++k) {
      const std::uint32_t j = m.pair_j[k];
      const double dx = p.x_m[i] - p.x_m[j], dy = p.y_m[i] - p.y_m[j], rs = p.radius_m[i] + p.radius_m[j];
      if (dx * dx + dy * dy < rs * rs) {
        ++count[i];
        ++count[j];
      }
    }
    for (std::uint32_t k = m.wall_start[i]; k < m.wall_start[i + 1]; ++k) {
      double cx, cy;
      ClosestPointOnWall(walls_[m.wall_index[k]], p.x_m[i], p.y_m[i], &cx, &cy);
      const double dx = p.x_m[i] - cx, dy = p.y_m[i] - cy;
      if (dx * dx + dy * dy < p.radius_m[i] * p.radius_m[i]) ++count[i];
    }
  }
  return count;
}

void Solver::EnsureNeighbours() {
  if (impl_->need_rebuild) Rebuild();
}

void Solver::Rebuild() {
  Impl& m = *impl_;
  Particles& p = particles_;
  const std::size_t n = p.size();
  ++rebuild_count_;
  m.need_rebuild = false;

  // 1. Carry the tangential springs by grain-id key (dropping those of re-injected grains).
  m.old_pairs.clear();
  m.old_walls.clear();
  if (m.pair_start.size() == n + 1) {
    for (std::size_t i = 0; i < n; ++i) {
      for (std::uint32_t k = m.pair_start[i]; k < m.pair_start[i + 1]; ++k) {
        const double s = m.pair_spring[k];
        const std::uint32_t j = m.pair_j[k];
        if (s == 0.0 || m.moved[i] || m.moved[j]) continue;
        m.old_pairs.push_back({PairKey(p.id[i], p.id[j]), s});
      }
      for (std::uint32_t k = m.wall_start[i]; k < m.wall_start[i + 1]; ++k)
        if (m.wall_spring[k] != 0.0 && !m.moved[i])
          m.old_walls.push_back({WallKey(p.id[i], m.wall_index[k]), m.wall_spring[k]});
    }
  }
  std::sort(m.old_pairs.begin(), m.old_pairs.end());
  std::sort(m.old_walls.begin(), m.old_walls.end());
  std::fill(m.moved.begin(), m.moved.end(), 0);

  // 2. Cell list over the current extent of the grains.
  double r_max = 0.0, x_lo = 1e300, x_hi = -1e300, y_lo = 1e300, y_hi = -1e300;
  for (std::size_t i = 0; i < n; ++i) {
    r_max = std::max(r_max, p.radius_m[i]);
    x_lo = std::min(x_lo, p.x_m[i]);
    x_hi = std::max(x_hi, p.x_m[i]);
    y_lo = std::min(y_lo, p.y_m[i]);
    y_hi = std::max(y_hi, p.y_m[i]);
  }
  if (n == 0) x_lo = x_hi = y_lo = y_hi = 0.0;
  double cell = 2.0 * r_max + m.skin;
  if (!(cell > 0.0)) cell = 1.0;
  // Keep the grid at most ~4 cells per grain (a stray grain far away must not blow up memory).
  const double max_cells = 4.0 * static_cast<double>(n) + 64.0;
  while (((x_hi - x_lo) / cell + 1.0) * ((y_hi - y_lo) / cell + 1.0) > max_cells) cell *= 2.0;
  const auto ncx = static_cast<std::size_t>((x_hi - x_lo) / cell) + 1;
  const auto ncy = static_cast<std::size_t>((y_hi - y_lo) / cell) + 1;
  const std::size_t ncell = ncx * ncy;
  m.cell_of.resize(n);
  m.cell_start.assign(ncell + 1, 0);
  for (std::size_t i = 0; i < n; ++i) {
    const auto cx = std::min(static_cast<std::size_t>((p.x_m[i] - x_lo) / cell), ncx - 1);
    const auto cy = std::min(static_cast<std::size_t>((p.y_m[i] - y_lo) / cell), ncy - 1);
    m.cell_of[i] = static_cast<std::uint32_t>(cy * ncx + cx);
    ++m.cell_start[m.cell_of[i] + 1];
  }
  for (std::size_t c = 0; c < ncell; ++c) m.cell_start[c + 1] += m.cell_start[c];
  m.order.resize(n);
  {
    std::vector<std::uint32_t> fill(m.cell_start.begin(), m.cell_start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) m.order[fill[m.cell_of[i]]++] = static_cast<std::uint32_t>(i);
  }

  // 3. Sort grains by cell (counting sort, stable: deterministic) and carry per-grain state along.
  if (options_.sort_grains) {
    p.Reorder(m.order);
    std::vector<double> s(n);
    for (std::size_t k = 0; k < n; ++k) s[k] = m.anchor_x[m.order[k]];
    m.anchor_x.swap(s);
    s.resize(n);
    for (std::size_t k = 0; k < n; ++k) s[k] = m.anchor_y[m.order[k]];
    m.anchor_y.swap(s);
    std::vector<std::uint32_t> cells(n);
    for (std::size_t k = 0; k < n; ++k) cells[k] = m.cell_of[m.order[k]];
    m.cell_of.swap(cells);
    for (std::size_t k = 0; k < n; ++k) m.order[k] = static_cast<std::uint32_t>(k);
  }
  m.cell_items = m.order;  // grains listed cell by cell

  // 4. Half Verlet list: pairs (i, j), j > i, closer than r_i + r_j + skin.
  m.pair_start.assign(n + 1, 0);
  m.pair_j.clear();
  m.pair_spring.clear();
  for (std::size_t i = 0; i < n; ++i) {
    m.pair_start[i] = static_cast<std::uint32_t>(m.pair_j.size());
    const std::size_t c = m.cell_of[i];
    const std::size_t cx = c % ncx, cy = c / ncx;
    for (std::size_t yy = (cy > 0 ? cy - 1 : 0); yy <= std::min(cy + 1, ncy - 1); ++yy) {
      for (std::size_t xx = (cx > 0 ? cx - 1 : 0); xx <= std::min(cx + 1, ncx - 1); ++xx) {
        const std::size_t cc = yy * ncx + xx;
        for (std::uint32_t q = m.cell_start[cc]; q < m.cell_start[cc + 1]; ++q) {
          const std::uint32_t j = m.cell_items[q];
          if (j <= i) continue;
          const double dx = p.x_m[i] - p.x_m[j], dy = p.y_m[i] - p.y_m[j];
          const double cut = p.radius_m[i] + p.radius_m[j] + m.skin;
          if (dx * dx + dy * dy < cut * cut) m.pair_j.push_back(j);
        }
      }
    }
    // ascending partners: forward, cache-friendly access in the force loop
    std::sort(m.pair_j.begin() + m.pair_start[i], m.pair_j.end());
  }
  m.pair_start[n] = static_cast<std::uint32_t>(m.pair_j.size());
  m.pair_spring.assign(m.pair_j.size(), 0.0);
  m.pair_i.resize(m.pair_j.size());
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t k = m.pair_start[i]; k < m.pair_start[i + 1]; ++k) m.pair_i[k] = static_cast<std::uint32_t>(i);
  m.inv_radius.resize(n);
  for (std::size_t i = 0; i < n; ++i) m.inv_radius[i] = 1.0 / p.radius_m[i];
  if (!m.old_pairs.empty()) {
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t k = m.pair_start[i]; k < m.pair_start[i + 1]; ++k) {
        const std::uint32_t j = m.pair_j[k];
        m.pair_spring[k] = LookUp(m.old_pairs, PairKey(p.id[i], p.id[j]));
      }
  }

  // 5. Wall candidates per grain.
  m.wall_start.assign(n + 1, 0);
  m.wall_index.clear();
  for (std::size_t i = 0; i < n; ++i) {
    m.wall_start[i] = static_cast<std::uint32_t>(m.wall_index.size());
    const double cut = p.radius_m[i] + m.skin;
    for (std::size_t w = 0; w < walls_.size(); ++w) {
      double cx, cy;
      ClosestPointOnWall(walls_[w], p.x_m[i], p.y_m[i], &cx, &cy);
      const double dx = p.x_m[i] - cx, dy = p.y_m[i] - cy;
      if (dx * dx + dy * dy < cut * cut) m.wall_index.push_back(static_cast<std::uint32_t>(w));
    }
  }
  m.wall_start[n] = static_cast<std::uint32_t>(m.wall_index.size());
  m.wall_spring.assign(m.wall_index.size(), 0.0);
  if (!m.old_walls.empty())
    for (std::size_t i = 0; i < n; ++i)
      for (std::uint32_t k = m.wall_start[i]; k < m.wall_start[i + 1]; ++k)
        m.wall_spring[k] = LookUp(m.old_walls, WallKey(p.id[i], m.wall_index[k]));

  m.x_ref = p.x_m;
  m.y_ref = p.y_m;
  PartitionThreads();
}

void Solver::PartitionThreads() {
  // 6. Blocks of kBlockGrains grains (the same for every thread count) with their spill ranges,
  //    then thread chunks of whole blocks balanced by work (pairs + walls + one per grain).
  Impl& m = *impl_;
  const std::size_t n = particles_.size();
  const std::size_t blocks = (n + kBlockGrains - 1) / kBlockGrains;
  m.spill_end.assign(blocks, 0);
  m.spill_offset.assign(blocks + 1, 0);
  m.first_reach.resize(blocks);
  m.block_capacity = 0;
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t g0 = b * kBlockGrains, g1 = std::min(n, g0 + kBlockGrains);
    std::size_t end = g1;
    for (std::uint32_t k = m.pair_start[g0]; k < m.pair_start[g1]; ++k) end = std::max<std::size_t>(end, m.pair_j[k] + 1);
    m.spill_end[b] = end;
    // three arrays of end − g1 values, padded to whole cache lines (8 doubles)
    m.spill_offset[b + 1] = m.spill_offset[b] + (3 * (end - g1) + 7) / 8 * 8;
    m.block_capacity = std::max<std::size_t>(m.block_capacity, m.pair_start[g1] - m.pair_start[g0]);
    m.first_reach[b] = b;
  }
  for (std::size_t b = 0; b < blocks; ++b)
    for (std::size_t c = b + 1; c < blocks && c * kBlockGrains < m.spill_end[b]; ++c)
      m.first_reach[c] = std::min(m.first_reach[c], b);
  m.spill.assign(m.spill_offset[blocks], 0.0);  // AddSpills leaves it zero again after reading

  const int t_count = m.threads;
  m.chunk.assign(t_count + 1, n);
  m.chunk[0] = 0;
  const auto work_before = [&](std::size_t b) {  // work of the grains before block b
    const std::size_t g = std::min(n, b * kBlockGrains);
    return static_cast<double>(m.pair_start[g] + m.wall_start[g] + g);
  };
  const double total = work_before(blocks);
  std::size_t b = 0;
  for (int t = 1; t < t_count; ++t) {  // the block boundary nearest to a t / T share of the work
    const double target = total * t / t_count;
    while (b < blocks && work_before(b) < target) ++b;
    if (b > 0 && m.chunk[t - 1] < (b - 1) * kBlockGrains && target - work_before(b - 1) < work_before(b) - target) --b;
    m.chunk[t] = std::min(n, b * kBlockGrains);
  }
  // Grains [chunk[t], kick_from[t]) receive spills of lower threads' blocks (added after a barrier).
  m.kick_from.assign(t_count, 0);
  for (int t = 0; t < t_count; ++t) {
    const std::size_t begin = m.chunk[t], end = m.chunk[t + 1];
    std::size_t kick_from = begin;
    for (std::size_t lower = 0; lower * kBlockGrains < begin; ++lower)
      kick_from = std::max(kick_from, std::min(m.spill_end[lower], end));
    m.kick_from[t] = kick_from;
  }
  m.block_pairs.resize(t_count);
  for (int t = 0; t < t_count; ++t) m.block_pairs[t].assign(4 * m.block_capacity, 0.0);
  m.records.resize(t_count);
  m.thread_max_overlap.assign(t_count, 0.0);
  m.thread_max_fraction.assign(t_count, 0.0);
  m.thread_overlap_problem.assign(t_count, Problem{});
  m.thread_position_problem.assign(t_count, Problem{});
  m.thread_max_disp2.assign(t_count, 0.0);
}

namespace {

// Largest of 0 and v[k0 .. k1). Eight independent maxima, so there is no loop-carried dependency
// through one register (a single running maximum costs a compare-and-select latency per pair).
inline double RangeMax(const double* __restrict v, std::size_t k0, std::size_t k1) {
  double m[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  std::size_t k = k0;
  for (; k + 8 <= k1; k += 8)
    for (int l = 0; l < 8; ++l) m[l] = v[k + l] > m[l] ? v[k + l] : m[l];
  for (; k < k1; ++k) m[0] = v[k] > m[0] ? v[k] : m[0];
  double r = 0.0;
  for (int l = 0; l < 8; ++l) r = m[l] > r ? m[l] : r;
  return r;
}

// Largest of 0 and the overlap fraction δ / min(r_i, r_j) over the pairs k0 .. k1 (polydisperse),
// the overlap of pair k at pov[k − k0].
inline double RangeMaxFraction(const double* __restrict pov, const std::uint32_t* __restrict pi,
                               const std::uint32_t* __restrict pj, const double* __restrict inv_rad, std::size_t k0,
                               std::size_t k1) {
  double m[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  std::size_t k = k0;
  for (; k + 8 <= k1; k += 8)
    for (int l = 0; l < 8; ++l) {
      const double a = inv_rad[pi[k + l]], b = inv_rad[pj[k + l]];
      const double f = pov[k + l - k0] * (a > b ? a : b);
      m[l] = f > m[l] ? f : m[l];
    }
  for (; k < k1; ++k) {
    const double a = inv_rad[pi[k]], b = inv_rad[pj[k]];
    const double f = pov[k - k0] * (a > b ? a : b);
    m[0] = f > m[0] ? f : m[0];
  }
  double r = 0.0;
  for (int l = 0; l < 8; ++l) r = m[l] > r ? m[l] : r;
  return r;
}

// Second half kick of grains [0, count) (pointers offset to the chunk): v += ½ dt (F/m + g),
// ω += ½ dt T/I. A free function over restrict pointers, so that it vectorises.
void HalfKick(std::size_t count, double dt, double gx, double gy, bool rotation, double* __restrict vx,
              double* __restrict vy, double* __restrict om, const double* __restrict fx, const double* __restrict fy,
              const double* __restrict tq, const double* __restrict im, const double* __restrict ii) {
  const double half = 0.5 * dt;
  for (std::size_t i = 0; i < count; ++i) {
    vx[i] += half * (fx[i] * im[i] + gx);
    vy[i] += half * (fy[i] * im[i] + gy);
  }
  if (rotation)
    for (std::size_t i = 0; i < count; ++i) om[i] += half * tq[i] * ii[i];
}

// What one thread's force evaluation reads and writes: pointers into the solver's arrays and the
// constants of the run, taken once per evaluation. The phases below copy what they use into
// local restrict pointers (the arrays do not alias), so that their loops stay as tight as one
// function's.
struct ForceArrays {
  std::size_t n = 0;
  const double *x = nullptr, *y = nullptr, *rad = nullptr, *mass = nullptr, *inv_mass = nullptr,
               *inv_inertia = nullptr, *inv_rad = nullptr;
  double *vx = nullptr, *vy = nullptr, *om = nullptr;  // read by the law, written by the half kick
  double *fx = nullptr, *fy = nullptr, *tq = nullptr;
  const std::uint32_t *pstart = nullptr, *pi = nullptr, *pj = nullptr;
  double* pair_spring = nullptr;
  const Wall* walls = nullptr;
  const std::uint32_t *wstart = nullptr, *widx = nullptr;
  double* wall_spring = nullptr;
  double *anchor_x = nullptr, *anchor_y = nullptr;
  // Block b's spill: fx, fy, torque on grains [BlockEnd(b), spill_end[b]), three arrays of that
  // length from spill + spill_offset[b].
  double* spill = nullptr;
  const std::size_t *spill_end = nullptr, *spill_offset = nullptr, *first_reach = nullptr;
  double* block_buffer = nullptr;  // this thread's pass-A results, 4 arrays of block_capacity
  std::size_t block_capacity = 0;
  HertzMindlinParams gg, gw;
  double dt = 0.0, gx = 0.0, gy = 0.0, overlap_limit = 0.0;
  double mono_r_star = 0.0, mono_m_star = 0.0, plate_omega = 0.0, plate_mu_g = 0.0;
  bool simd_pairs = false, rotation = false;
};

inline std::size_t BlockEnd(const ForceArrays& a, std::size_t b) { return std::min(a.n, (b + 1) * kBlockGrains); }

// Largest overlap and overlap fraction of one thread's blocks so far, and the first grain beyond
// the limit (in block order).
struct OverlapStats {
  double max_overlap = 0.0, max_fraction = 0.0;
  Problem problem;
};

// Phase 1 (pass A) of block [g0, g1): the law on each of its pairs into the block buffer; the
// block's largest overlap and fraction; the first grain of the block with a pair beyond the limit.
template <typename Law, bool kMono>
void PairPhase(const ForceArrays& a, std::size_t g0, std::size_t g1, OverlapStats* stats) {
  const std::uint32_t* __restrict pstart = a.pstart;
  const std::uint32_t* __restrict pj = a.pj;
  const double* __restrict inv_rad = a.inv_rad;
  const std::size_t cap = a.block_capacity;
  double* bfx = a.block_buffer;
  const double* __restrict bov = bfx + 3 * cap;
  const std::size_t kb = pstart[g0], k1 = pstart[g1];  // the pairs of the block
  const PairPassData pass{a.x,  a.y,   a.vx,       a.vy,       a.om,       a.rad, a.mass,        a.pi,
                          a.pj, a.pair_spring, bfx, bfx + cap, bfx + 2 * cap, bfx + 3 * cap, kb, a.mono_r_star,
                          a.mono_m_star};
  std::size_t k = kb;
  if (a.simd_pairs) k = PairForces<SimdPairs, Law, kMono>(a.gg, a.dt, pass, k, k1);
  PairForces<double, Law, kMono>(a.gg, a.dt, pass, k, k1);
  const double block_overlap = RangeMax(bov, 0, k1 - kb);
  stats->max_overlap = block_overlap > stats->max_overlap ? block_overlap : stats->max_overlap;
  const double block_fraction = kMono ? block_overlap * inv_rad[0] : RangeMaxFraction(bov, a.pi, pj, inv_rad, kb, k1);
  stats->max_fraction = block_fraction > stats->max_fraction ? block_fraction : stats->max_fraction;
  if (block_fraction > a.overlap_limit && stats->problem.index > a.n) {
    // Rare: the first grain of this block with a pair beyond the limit.
    for (std::size_t i = g0; i < g1 && stats->problem.index > a.n; ++i)
      for (std::uint32_t q = pstart[i]; q < pstart[i + 1]; ++q) {
        const double frac = bov[q - kb] * std::max(inv_rad[i], inv_rad[pj[q]]);
        if (frac > a.overlap_limit) {
          stats->problem = {i, frac};
          break;
        }
      }
  }
}

// Force and torque on one grain, summed in a fixed order: its pairs, its walls, the plate.
struct GrainSum {
  double fx = 0.0, fy = 0.0, tq = 0.0;
};

// Phase 2a: the pairs of grain i (of the block ending at g1, first pair kb) from the block buffer:
// the force on i into *sum, the opposite on j directly when j is in the block, else into the
// block's spill sx/sy/st (index j − g1), in pair order.
template <bool kTangential, bool kMono, bool kRecord>
inline void ScatterPairs(const ForceArrays& a, std::size_t i, std::size_t g1, std::size_t kb, double* __restrict sx,
                         double* __restrict sy, double* __restrict st, GrainSum* sum,
                         std::vector<ContactRecord>* rec) {
  double* __restrict fx = a.fx;
  double* __restrict fy = a.fy;
  double* __restrict tq = a.tq;
  const double* __restrict rad = a.rad;
  const std::uint32_t* __restrict pj = a.pj;
  const std::size_t cap = a.block_capacity;
  const double* __restrict bfx = a.block_buffer;
  const double* __restrict bfy = bfx + cap;
  const double* __restrict bft = bfx + 2 * cap;
  const double* __restrict bov = bfx + 3 * cap;
  const double ri = rad[i];
  double fxi = 0.0, fyi = 0.0, tqi = 0.0;
  for (std::uint32_t k = a.pstart[i]; k < a.pstart[i + 1]; ++k) {
    const std::uint32_t j = pj[k];
    const double cfx = bfx[k - kb], cfy = bfy[k - kb];
    fxi += cfx;
    fyi += cfy;
    if (j < g1) {
      fx[j] -= cfx;
      fy[j] -= cfy;
    } else {
      sx[j - g1] -= cfx;
      sy[j - g1] -= cfy;
    }
    if constexpr (kTangential) {
      const double ft = bft[k - kb];
      const double rj = kMono ? ri : rad[j];
      tqi -= ri * ft;
      if (j < g1)
        tq[j] -= rj * ft;
      else
        st[j - g1] -= rj * ft;
    }
    if constexpr (kRecord) {
      const double d = bov[k - kb];
      const double dx = a.x[i] - a.x[j], dy = a.y[i] - a.y[j];
      const double r = std::sqrt(dx * dx + dy * dy);
      if (d > 0.0) {
        const double nx = dx / r, ny = dy / r;
        const double arm = ri - 0.5 * d;  // middle of the overlap
        rec->push_back({.i = static_cast<std::uint32_t>(i), .j = static_cast<std::int32_t>(j), .x_m = a.x[i] - arm * nx,
                        .y_m = a.y[i] - arm * ny, .fx_N = cfx, .fy_N = cfy, .nx = nx, .ny = ny, .overlap_m = d});
      }
    }
  }
  sum->fx = fxi;
  sum->fy = fyi;
  sum->tq = tqi;
}

// Phase 2b: grain–wall contacts of grain i (wall: infinite mass and radius, R* = r_i, m* = m_i)
// into *sum, with the overlap statistics.
template <typename Law, bool kRecord>
inline void WallForces(const ForceArrays& a, std::size_t i, GrainSum* sum, OverlapStats* stats,
                       std::vector<ContactRecord>* rec) {
  constexpr bool kTangential = Law::kTangential;
  double* __restrict wspring = a.wall_spring;
  const double xi = a.x[i], yi = a.y[i], vxi = a.vx[i], vyi = a.vy[i], ri = a.rad[i];
  const double wi = kTangential ? a.om[i] : 0.0;
  for (std::uint32_t k = a.wstart[i]; k < a.wstart[i + 1]; ++k) {
    double cx, cy;
    ClosestPointOnWall(a.walls[a.widx[k]], xi, yi, &cx, &cy);
    const double dx = xi - cx, dy = yi - cy;
    const double r2 = dx * dx + dy * dy;
    if (r2 >= ri * ri) {
      if constexpr (kTangential) wspring[k] = 0.0;
      continue;
    }
    const double r = std::sqrt(r2);
    const double inv_r = 1.0 / r;
    const double nx = dx * inv_r, ny = dy * inv_r;
    PairGeometry g;
    g.overlap_m = ri - r;
    g.v_n_m_s = -(vxi * nx + vyi * ny);
    g.v_t_m_s = kTangential ? -vxi * ny + vyi * nx - ri * wi : 0.0;
    g.r_star_m = ri;
    g.m_star_kg = a.mass[i];
    const ContactForce f = Law::Evaluate(a.gw, g, a.dt, &wspring[k]);
    const double cfx = f.f_n_N * nx - f.f_t_N * ny;
    const double cfy = f.f_n_N * ny + f.f_t_N * nx;
    sum->fx += cfx;
    sum->fy += cfy;
    if constexpr (kTangential) sum->tq -= ri * f.f_t_N;
    const double fraction = g.overlap_m / ri;
    if (g.overlap_m > stats->max_overlap) stats->max_overlap = g.overlap_m;
    if (fraction > stats->max_fraction) stats->max_fraction = fraction;
    if (fraction > a.overlap_limit && stats->problem.index > a.n) stats->problem = {i, fraction};
    if constexpr (kRecord) {
      // The contact point (cx, cy) is on the wall surface.
      rec->push_back({.i = static_cast<std::uint32_t>(i), .j = -1 - static_cast<std::int32_t>(a.widx[k]), .x_m = cx,
                      .y_m = cy, .fx_N = cfx, .fy_N = cfy, .nx = nx, .ny = ny, .overlap_m = g.overlap_m});
    }
  }
}

// Phase 2 (pass B) of block b = [g0, g1): per grain its pairs, walls and plate friction, added to
// what lower grains of the block gave it.
template <typename Law, bool kMono, bool kPlate, bool kRecord>
void GrainPhase(const ForceArrays& a, std::size_t b, std::size_t g0, std::size_t g1, OverlapStats* stats,
                std::vector<ContactRecord>* rec) {
  constexpr bool kTangential = Law::kTangential;
  double* __restrict fx = a.fx;
  double* __restrict fy = a.fy;
  double* __restrict tq = a.tq;
  const std::size_t kb = a.pstart[g0];
  const std::size_t spill_n = a.spill_end[b] - g1;
  double* sx = a.spill + a.spill_offset[b];
  for (std::size_t i = g0; i < g1; ++i) {
    GrainSum sum;
    ScatterPairs<kTangential, kMono, kRecord>(a, i, g1, kb, sx, sx + spill_n, sx + 2 * spill_n, &sum, rec);
    WallForces<Law, kRecord>(a, i, &sum, stats, rec);
    if constexpr (kPlate) {
      const PlateAccel acc =
          PlateFrictionAccel(a.plate_mu_g, a.plate_omega, a.vx[i], a.vy[i], a.dt, &a.anchor_x[i], &a.anchor_y[i]);
      sum.fx += a.mass[i] * acc.ax_m_s2;
      sum.fy += a.mass[i] * acc.ay_m_s2;
    }
    fx[i] += sum.fx;
    fy[i] += sum.fy;
    if constexpr (kTangential) tq[i] += sum.tq;
  }
}

// Phase 3: adds the spills of the lower blocks that reach grains [lo, hi) of block c, in block
// order (the fixed summation order: block c's own sums, then block first_reach[c], …, c − 1),
// and zeroes what it read for the next evaluation.
void AddSpills(const ForceArrays& a, std::size_t c, std::size_t lo, std::size_t hi) {
  double* __restrict fx = a.fx;
  double* __restrict fy = a.fy;
  double* __restrict tq = a.tq;
  for (std::size_t b = a.first_reach[c]; b < c; ++b) {
    const std::size_t s0 = BlockEnd(a, b), s_n = a.spill_end[b] - s0;
    const std::size_t i0 = std::max(lo, s0), i1 = std::min(hi, a.spill_end[b]);
    if (i0 >= i1) continue;
    double* __restrict sx = a.spill + a.spill_offset[b];  // grain i at sx[i - s0]
    double* __restrict sy = sx + s_n;
    double* __restrict st = sy + s_n;
    for (std::size_t i = i0; i < i1; ++i) {
      fx[i] += sx[i - s0];
      fy[i] += sy[i - s0];
      sx[i - s0] = 0.0;
      sy[i - s0] = 0.0;
    }
    if (a.rotation)
      for (std::size_t i = i0; i < i1; ++i) {
        tq[i] += st[i - s0];
        st[i - s0] = 0.0;
      }
  }
}

// Phase 3 and the second half kick for grains [lo, hi) of the blocks from lo on.
void CompleteGrains(const ForceArrays& a, std::size_t lo, std::size_t hi, bool half_kick) {
  for (std::size_t g = lo; g < hi;) {
    const std::size_t c = g / kBlockGrains, g1 = std::min(hi, BlockEnd(a, c));
    AddSpills(a, c, g, g1);
    g = g1;
  }
  if (half_kick && hi > lo)
    HalfKick(hi - lo, a.dt, a.gx, a.gy, a.rotation, a.vx + lo, a.vy + lo, a.om + lo, a.fx + lo, a.fy + lo, a.tq + lo,
             a.inv_mass + lo, a.inv_inertia + lo);
}

// Phases 1 and 2 on the blocks of grains [begin, end); then, while the block is in L1, phase 3
// and the half kick of its grains from kick_from on, which no lower thread's block reaches.
template <typename Law, bool kMono, bool kPlate, bool kRecord>
void OwnBlocks(const ForceArrays& a, std::size_t begin, std::size_t end, std::size_t kick_from, bool half_kick,
               OverlapStats* stats, std::vector<ContactRecord>* rec) {
  for (std::size_t g0 = begin; g0 < end; g0 += kBlockGrains) {
    const std::size_t b = g0 / kBlockGrains, g1 = BlockEnd(a, b);
    PairPhase<Law, kMono>(a, g0, g1, stats);
    GrainPhase<Law, kMono, kPlate, kRecord>(a, b, g0, g1, stats, rec);
    if (g1 > kick_from) CompleteGrains(a, std::max(g0, kick_from), g1, half_kick);
  }
}

}  // namespace

void Solver::ForcesOnChunk(int t, bool half_kick, bool record) {
  // Every grain's force and torque are summed in an order fixed by the blocks alone, not by the
  // threads: within its block (pairs of lower grains of the block as they come, then its own
  // pairs, walls and plate), then the spills of lower blocks in block order. A thread owns whole
  // blocks: the result is bit-identical for every thread count.
  Impl& m = *impl_;
  Particles& p = particles_;
  ForceArrays a;
  a.n = p.size();
  a.x = p.x_m.data();
  a.y = p.y_m.data();
  a.rad = p.radius_m.data();
  a.mass = p.mass_kg.data();
  a.inv_mass = p.inv_mass.data();
  a.inv_inertia = p.inv_inertia.data();
  a.inv_rad = m.inv_radius.data();
  a.vx = p.vx_m_s.data();
  a.vy = p.vy_m_s.data();
  a.om = p.omega_rad_s.data();
  a.fx = p.fx_N.data();
  a.fy = p.fy_N.data();
  a.tq = p.torque_N_m.data();
  a.pstart = m.pair_start.data();
  a.pi = m.pair_i.data();
  a.pj = m.pair_j.data();
  a.pair_spring = m.pair_spring.data();
  a.walls = walls_.data();
  a.wstart = m.wall_start.data();
  a.widx = m.wall_index.data();
  a.wall_spring = m.wall_spring.data();
  a.anchor_x = m.anchor_x.data();
  a.anchor_y = m.anchor_y.data();
  a.spill = m.spill.data();
  a.spill_end = m.spill_end.data();
  a.spill_offset = m.spill_offset.data();
  a.first_reach = m.first_reach.data();
  a.block_buffer = m.block_pairs[t].data();
  a.block_capacity = m.block_capacity;
  a.gg = m.grain_grain;
  a.gw = m.grain_wall;
  a.dt = options_.time_step_s;
  a.gx = options_.gravity_x_m_s2;
  a.gy = options_.gravity_y_m_s2;
  a.overlap_limit = options_.max_overlap_fraction;
  a.mono_r_star = m.mono_r_star;
  a.mono_m_star = m.mono_m_star;
  a.plate_omega = m.plate_omega;
  a.plate_mu_g = m.plate_mu_g;
  a.simd_pairs = m.simd_pairs;
  a.rotation = m.tangential;

  const std::size_t begin = m.chunk[t], end = m.chunk[t + 1], kick_from = m.kick_from[t];
  std::fill(a.fx + begin, a.fx + end, 0.0);
  std::fill(a.fy + begin, a.fy + end, 0.0);
  std::fill(a.tq + begin, a.tq + end, 0.0);
  std::vector<ContactRecord>& rec = m.records[t];
  if (record) rec.clear();
  OverlapStats stats;
  auto run = [&](auto law, auto mono_flag, auto plate_flag, auto record_flag) {
    OwnBlocks<decltype(law), decltype(mono_flag)::value, decltype(plate_flag)::value, decltype(record_flag)::value>(
        a, begin, end, kick_from, half_kick, &stats, &rec);
  };
  std::visit(run, m.law, ToFlag(m.mono), ToFlag(options_.plate.enabled), ToFlag(record));
  m.thread_max_overlap[t] = stats.max_overlap;
  m.thread_max_fraction[t] = stats.max_fraction;
  m.thread_overlap_problem[t] = stats.problem;

  Barrier(t);
  // The grains that lower threads' blocks reach: their spills, then the half kick.
  CompleteGrains(a, begin, kick_from, half_kick);
}

void Solver::FinishForces(bool record) {
  Impl& m = *impl_;
  max_overlap_m_ = 0.0;
  max_overlap_fraction_ = 0.0;
  for (int t = 0; t < m.threads; ++t) {
    max_overlap_m_ = std::max(max_overlap_m_, m.thread_max_overlap[t]);
    max_overlap_fraction_ = std::max(max_overlap_fraction_, m.thread_max_fraction[t]);
  }
  if (record) {
    contacts_.clear();
    for (int t = 0; t < m.threads; ++t) contacts_.insert(contacts_.end(), m.records[t].begin(), m.records[t].end());
    contacts_step_ = step_;
  }
}

void Solver::Barrier(int /*t*/) {
  if (impl_->threads > 1) impl_->barrier.Wait(impl_->threads);
}

void Solver::ComputeForces(bool half_kick) {
  Impl& m = *impl_;
  const bool record = m.record_next;
  m.record_next = false;
  auto job = [&](int t) { ForcesOnChunk(t, half_kick, record); };
  RunOnThreads(m.threads, job);
  FinishForces(record);
}

namespace {

// First half kick and drift of grains [0, count) (pointers offset to the chunk); plain loops over
// restrict pointers, so that they vectorise.
void KickDrift(std::size_t count, double dt, double gx, double gy, bool rotation, double* __restrict x,
               double* __restrict y, double* __restrict vx, double* __restrict vy, double* __restrict om,
               const double* __restrict fx, const double* __restrict fy, const double* __restrict tq,
               const double* __restrict im, const double* __restrict ii) {
  const double half = 0.5 * dt;
  for (std::size_t i = 0; i < count; ++i) {
    vx[i] += half * (fx[i] * im[i] + gx);
    vy[i] += half * (fy[i] * im[i] + gy);
    x[i] += dt * vx[i];
    y[i] += dt * vy[i];
  }
  if (rotation)
    for (std::size_t i = 0; i < count; ++i) om[i] += half * tq[i] * ii[i];
}

inline bool Outside(const Box& box, double x, double y) {
  return !(x >= box.x_min_m && x <= box.x_max_m && y >= box.y_min_m && y <= box.y_max_m);  // true for NaN
}

// Largest squared displacement from (xr, yr) over grains [0, count), and whether one is outside
// the box. Eight running maxima and an OR: no loop-carried compare-and-select chain.
double MaxDisplacement2(std::size_t count, const Box& box, const double* __restrict x, const double* __restrict y,
                        const double* __restrict xr, const double* __restrict yr, bool* outside) {
  double d2max[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  int out = 0;
  std::size_t i = 0;
  for (; i + 8 <= count; i += 8)
    for (int l = 0; l < 8; ++l) {
      const double ddx = x[i + l] - xr[i + l], ddy = y[i + l] - yr[i + l];
      const double d2 = ddx * ddx + ddy * ddy;
      d2max[l] = d2 > d2max[l] ? d2 : d2max[l];
      out |= Outside(box, x[i + l], y[i + l]);
    }
  for (; i < count; ++i) {
    const double ddx = x[i] - xr[i], ddy = y[i] - yr[i];
    const double d2 = ddx * ddx + ddy * ddy;
    d2max[0] = d2 > d2max[0] ? d2 : d2max[0];
    out |= Outside(box, x[i], y[i]);
  }
  double max_d2 = 0.0;
  for (int l = 0; l < 8; ++l) max_d2 = d2max[l] > max_d2 ? d2max[l] : max_d2;
  *outside = out != 0;
  return max_d2;
}

}  // namespace

void Solver::KickDriftChunk(int t) {
  Impl& m = *impl_;
  Particles& p = particles_;
  const std::size_t n = p.size();
  const Box box = options_.domain;
  const std::size_t begin = m.chunk[t], end = m.chunk[t + 1], count = end - begin;
  KickDrift(count, options_.time_step_s, options_.gravity_x_m_s2, options_.gravity_y_m_s2,
            m.tangential, p.x_m.data() + begin, p.y_m.data() + begin,
            p.vx_m_s.data() + begin, p.vy_m_s.data() + begin, p.omega_rad_s.data() + begin, p.fx_N.data() + begin,
            p.fy_N.data() + begin, p.torque_N_m.data() + begin, p.inv_mass.data() + begin,
            p.inv_inertia.data() + begin);
  bool outside = false;
  m.thread_max_disp2[t] = MaxDisplacement2(count, box, p.x_m.data() + begin, p.y_m.data() + begin,
                                           m.x_ref.data() + begin, m.y_ref.data() + begin, &outside);
  Problem bad;
  if (outside)
    for (std::size_t k = begin; k < end && bad.index > n; ++k)
      if (Outside(box, p.x_m[k], p.y_m[k])) bad.index = k;
  m.thread_position_problem[t] = bad;
}

bool Solver::StepOnThread(int t, bool record) {
  // Half kick and drift of this thread's chunk, barrier, the rebuild decision (taken identically
  // by every thread from the per-thread results), the rebuild by thread 0 if needed, then forces
  // and the second half kick (ForcesOnChunk, one more barrier inside). False when a grain left
  // the domain (no force evaluation took place).
  Impl& m = *impl_;
  const std::size_t n = particles_.size();
  const double half_skin = 0.5 * m.skin;
  KickDriftChunk(t);
  Barrier(t);
  double max_d2 = 0.0;
  for (int s = 0; s < m.threads; ++s) {
    if (m.thread_position_problem[s].index < n) return false;
    max_d2 = std::max(max_d2, m.thread_max_disp2[s]);
  }
  if (m.need_rebuild || max_d2 > half_skin * half_skin) {
    Barrier(t);  // every thread has read need_rebuild before thread 0 clears it
    if (t == 0) Rebuild();
    Barrier(t);
  }
  ForcesOnChunk(t, /*half_kick=*/true, record);
  return true;
}

StepStatus Solver::EndStep(bool forces_done, bool record) {
  Impl& m = *impl_;
  Particles& p = particles_;
  const std::size_t n = p.size();
  const Box box = options_.domain;
  StepStatus status;
  ++step_;
  if (!forces_done) {
    m.record_next = record;  // no force evaluation took place
    for (int t = 0; t < m.threads; ++t) {
      const std::size_t i = m.thread_position_problem[t].index;
      if (i >= n) continue;
      status.step = step_;
      status.grain_id = p.id[i];
      if (!std::isfinite(p.x_m[i]) || !std::isfinite(p.y_m[i]) || !std::isfinite(p.vx_m_s[i]) ||
          !std::isfinite(p.vy_m_s[i])) {
        status.code = StepCode::kNonFinite;
        status.value = p.x_m[i];
        status.message = fmt::format("step {}: grain {} has a non-finite position or velocity "
                                     "(x = {}, y = {}, vx = {}, vy = {})",
                                     step_, p.id[i], p.x_m[i], p.y_m[i], p.vx_m_s[i], p.vy_m_s[i]);
      } else {
        status.code = StepCode::kEscaped;
        status.value = p.x_m[i] < box.x_min_m || p.x_m[i] > box.x_max_m ? p.x_m[i] : p.y_m[i];
        status.message = fmt::format("step {}: grain {} left the domain at ({}, {}) m (domain [{}, {}] x [{}, {}] m)",
                                     step_, p.id[i], p.x_m[i], p.y_m[i], box.x_min_m, box.x_max_m, box.y_min_m,
                                     box.y_max_m);
      }
      return status;
    }
  }
  FinishForces(record);

  // Overlap check.
  for (int t = 0; t < m.threads; ++t) {
    const Problem& q = m.thread_overlap_problem[t];
    if (q.index < n) {
      status.code = StepCode::kExcessiveOverlap;
      status.step = step_;
      status.grain_id = p.id[q.index];
      status.value = q.value;
      status.message = fmt::format("step {}: grain {} overlaps by {:.3g} of its radius (limit {}); the time step "
                                   "is too large or the grains too soft for this impact",
                                   step_, p.id[q.index], q.value, options_.max_overlap_fraction);
      return status;
    }
  }

  for (Observer* o : observers_) o->AfterStep(*this);
  if (stop_requested_) {
    stop_requested_ = false;
    status.code = StepCode::kStopped;
    status.step = step_;
    status.message = fmt::format("step {}: stopped: {}", step_, stop_reason_);
  }
  return status;
}

template <typename Self, typename Visit>
void Solver::ForEachSavedField(Self& self, SolverState& state, Visit&& visit) {
  auto& m = *self.impl_;
  visit(state.step, self.step_);
  visit(state.rebuild_count, self.rebuild_count_);
  visit(state.contacts_step, self.contacts_step_);
  visit(state.max_overlap_m, self.max_overlap_m_);
  visit(state.max_overlap_fraction, self.max_overlap_fraction_);
  visit(state.need_rebuild, m.need_rebuild);
  visit(state.record_next, m.record_next);
  visit(state.particles, self.particles_);
  visit(state.pair_start, m.pair_start);
  visit(state.pair_j, m.pair_j);
  visit(state.pair_spring, m.pair_spring);
  visit(state.wall_start, m.wall_start);
  visit(state.wall_index, m.wall_index);
  visit(state.wall_spring, m.wall_spring);
  visit(state.x_ref, m.x_ref);
  visit(state.y_ref, m.y_ref);
  visit(state.anchor_x, m.anchor_x);
  visit(state.anchor_y, m.anchor_y);
  visit(state.moved, m.moved);
}

SolverState Solver::SaveState() const {
  SolverState s;
  ForEachSavedField(*this, s, [](auto& saved, const auto& live) { saved = live; });
  return s;
}

void Solver::LoadState(SolverState s) {
  Impl& m = *impl_;
  const std::size_t n = particles_.size();
  const auto fail = [&](const std::string& what) {
    throw InputError(fmt::format("solver state: {} (solver of {} grains and {} walls)", what, n, walls_.size()));
  };
  if (s.particles.size() != n) fail(fmt::format("{} grains", s.particles.size()));
  if (s.pair_start.size() != n + 1 || s.wall_start.size() != n + 1) fail("no neighbour list of the right length (a state saved before Start()?)");
  if ((s.pair_start[n] != s.pair_j.size() || s.wall_start[n] != s.wall_index.size()))
    fail("neighbour list ends do not match its pairs");
  if (s.pair_spring.size() != s.pair_j.size() || s.wall_spring.size() != s.wall_index.size())
    fail("springs do not match the pairs");
  for (std::uint32_t j : s.pair_j)
    if (j >= n) fail(fmt::format("pair partner {} out of range", j));
  for (std::uint32_t w : s.wall_index)
    if (w >= walls_.size()) fail(fmt::format("wall {} out of range", w));
  for (const auto* v : {&s.x_ref, &s.y_ref})
    if (v->size() != n) fail("reference positions of the wrong length");
  if (s.anchor_x.size() != n || s.anchor_y.size() != n || s.moved.size() != n) fail("per-grain state of the wrong length");
  ForEachSavedField(*this, s, [](auto& saved, auto& live) { live = std::move(saved); });
  // Derived arrays of the list, as Rebuild() leaves them.
  m.pair_i.resize(m.pair_j.size());
  for (std::size_t i = 0; i < n; ++i)
    for (std::uint32_t k = m.pair_start[i]; k < m.pair_start[i + 1]; ++k) m.pair_i[k] = static_cast<std::uint32_t>(i);
  m.inv_radius.resize(n);
  for (std::size_t i = 0; i < n; ++i) m.inv_radius[i] = 1.0 / particles_.radius_m[i];
  PartitionThreads();
  started_ = true;
  finished_ = false;
}

StepStatus Solver::Step() { return Steps(1); }

StepStatus Solver::Steps(std::int64_t n_steps) {
  if (!started_) Start();
  Impl& m = *impl_;
  StepStatus status;
  if (n_steps <= 0) return status;
  // All steps in one parallel region (on the calling thread alone with one thread, where the
  // barriers do nothing): after each step thread 0 alone checks the results and runs the
  // observers (which may move grains) between two barriers.
  bool record = m.record_next;
  m.record_next = false;
  bool stop = false;
  std::exception_ptr failure;
  auto job = [&](int t) {
    for (std::int64_t k = 0; k < n_steps; ++k) {
      const bool forces_done = StepOnThread(t, record);
      Barrier(t);
      if (t == 0) {
        try {  // an exception must not leave the parallel region (observers write files)
          status = EndStep(forces_done, record);
        } catch (...) {
          failure = std::current_exception();
        }
        stop = failure || !status.ok() || k + 1 == n_steps;
        record = m.record_next;
        if (!stop) m.record_next = false;
      }
      Barrier(t);
      if (stop) break;
    }
  };
  RunOnThreads(m.threads, job);
  if (failure) std::rethrow_exception(failure);
  return status;
}

StepStatus Solver::Run(std::int64_t n_steps) {
  Start();
  const StepStatus status = Steps(n_steps);
  Finish();
  return status;
}

}  // namespace hopper::sim
