// Checkpoints of a hopper run: writing and reading the full state (layout in checkpoint.hpp).
// Every array is stored whole, doubles as IEEE float64 (bit-exact), indices and ids as int64.
#include "sim/scene/checkpoint.hpp"

#include <fmt/format.h>

#include <limits>
#include <sstream>

#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/h5md.hpp"
#include "core/output.hpp"

namespace hopper::sim {
namespace {

template <typename T>
std::vector<std::int64_t> ToInts(const std::vector<T>& v) {
  return std::vector<std::int64_t>(v.begin(), v.end());
}

template <typename T>
std::vector<T> FromInts(hid_t f, const std::string& path) {
  const std::vector<std::int64_t> v = H5ReadInts(f, path);
  std::vector<T> out(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (v[i] < static_cast<std::int64_t>(std::numeric_limits<T>::min()) ||
        v[i] > static_cast<std::int64_t>(std::numeric_limits<T>::max()))
      throw InputError(fmt::format("checkpoint {}: value {} out of range", path, v[i]));
    out[i] = static_cast<T>(v[i]);
  }
  return out;
}

void PutDoubles(hid_t f, const std::string& path, const std::vector<double>& v) { H5WriteDoubles(f, path, v, {v.size()}, ""); }
void PutInts(hid_t f, const std::string& path, const std::vector<std::int64_t>& v) { H5WriteInts(f, path, v, {v.size()}); }
void PutInt(hid_t f, const std::string& path, std::int64_t v) { H5WriteInts(f, path, {v}, {1}); }
void PutDouble(hid_t f, const std::string& path, double v) { H5WriteDoubles(f, path, {v}, {1}, ""); }

std::int64_t GetInt(hid_t f, const std::string& path) {
  const std::vector<std::int64_t> v = H5ReadInts(f, path);
  if (v.size() != 1) throw InputError(fmt::format("checkpoint {}: expected one value, found {}", path, v.size()));
  return v[0];
}
double GetDouble(hid_t f, const std::string& path) {
  const std::vector<double> v = H5ReadDoubles(f, path);
  if (v.size() != 1) throw InputError(fmt::format("checkpoint {}: expected one value, found {}", path, v.size()));
  return v[0];
}

// The grain arrays of Particles, by dataset name.
struct ParticleArrays {
  std::vector<std::pair<const char*, std::vector<double>*>> doubles;
};
ParticleArrays Arrays(Particles& p) {
  return {{{"x_m", &p.x_m},
           {"y_m", &p.y_m},
           {"vx_m_s", &p.vx_m_s},
           {"vy_m_s", &p.vy_m_s},
           {"omega_rad_s", &p.omega_rad_s},
           {"fx_N", &p.fx_N},
           {"fy_N", &p.fy_N},
           {"torque_N_m", &p.torque_N_m},
           {"radius_m", &p.radius_m},
           {"mass_kg", &p.mass_kg},
           {"inv_mass", &p.inv_mass},
           {"inertia_kg_m2", &p.inertia_kg_m2},
           {"inv_inertia", &p.inv_inertia}}};
}

void WriteSolver(hid_t f, SolverState s) {
  const std::string g = "/solver/";
  PutInt(f, g + "step", s.step);
  PutInt(f, g + "rebuild_count", s.rebuild_count);
  PutInt(f, g + "contacts_step", s.contacts_step);
  PutDouble(f, g + "max_overlap_m", s.max_overlap_m);
  PutDouble(f, g + "max_overlap_fraction", s.max_overlap_fraction);
  PutInt(f, g + "need_rebuild", s.need_rebuild ? 1 : 0);
  PutInt(f, g + "record_next", s.record_next ? 1 : 0);
  for (auto& [name, v] : Arrays(s.particles).doubles) PutDoubles(f, g + "particles/" + name, *v);
  PutInts(f, g + "particles/id", ToInts(s.particles.id));
  PutInts(f, g + "pair_start", ToInts(s.pair_start));
  PutInts(f, g + "pair_j", ToInts(s.pair_j));
  PutDoubles(f, g + "pair_spring_m", s.pair_spring);
  PutInts(f, g + "wall_start", ToInts(s.wall_start));
  PutInts(f, g + "wall_index", ToInts(s.wall_index));
  PutDoubles(f, g + "wall_spring_m", s.wall_spring);
  PutDoubles(f, g + "x_ref_m", s.x_ref);
  PutDoubles(f, g + "y_ref_m", s.y_ref);
  PutDoubles(f, g + "anchor_x_m", s.anchor_x);
  PutDoubles(f, g + "anchor_y_m", s.anchor_y);
  PutInts(f, g + "moved", ToInts(s.moved));
}

void WriteFill(hid_t f, const FillReport& r) {
  PutInt(f, "/fill/grains", r.grains);
  PutInt(f, "/fill/settle_steps", r.settle_steps);
  PutInt(f, "/fill/settled", r.settled ? 1 : 0);
  PutDoubles(f, "/fill/values", {r.settle_time_s, r.rms_speed_m_s, r.max_overlap_m, r.max_overlap_d, r.pile_height_m, r.wall_s});
}

FillReport ReadFill(hid_t f) {
  FillReport r;
  r.grains = GetInt(f, "/fill/grains");
  r.settle_steps = GetInt(f, "/fill/settle_steps");
  r.settled = GetInt(f, "/fill/settled") != 0;
  const std::vector<double> v = H5ReadDoubles(f, "/fill/values");
  if (v.size() != 6) throw InputError("checkpoint /fill/values: expected 6 values");
  r.settle_time_s = v[0], r.rms_speed_m_s = v[1], r.max_overlap_m = v[2], r.max_overlap_d = v[3], r.pile_height_m = v[4],
  r.wall_s = v[5];
  return r;
}

void WriteAccumulator(hid_t f, const std::string& g, const cg::TimeAveragedFields& a) {
  const cg::TimeAveragedFields::State s = a.state();
  PutInts(f, g + "/counts", {s.snapshots, s.in_block, s.blocks});
  PutDoubles(f, g + "/total", s.total);
  PutDoubles(f, g + "/block", s.block);
  PutDoubles(f, g + "/sum_b", s.sum_b);
  PutDoubles(f, g + "/sum_bb", s.sum_bb);
  PutDoubles(f, g + "/sum_cross", s.sum_cross);
}

void ReadAccumulator(hid_t f, const std::string& g, cg::TimeAveragedFields* a) {
  cg::TimeAveragedFields::State s;
  const std::vector<std::int64_t> c = H5ReadInts(f, g + "/counts");
  if (c.size() != 3) throw InputError(fmt::format("checkpoint {}/counts: expected 3 values", g));
  s.snapshots = static_cast<int>(c[0]), s.in_block = static_cast<int>(c[1]), s.blocks = static_cast<int>(c[2]);
  s.total = H5ReadDoubles(f, g + "/total");
  s.block = H5ReadDoubles(f, g + "/block");
  s.sum_b = H5ReadDoubles(f, g + "/sum_b");
  s.sum_bb = H5ReadDoubles(f, g + "/sum_bb");
  s.sum_cross = H5ReadDoubles(f, g + "/sum_cross");
  if (!a->SetState(s))
    throw InputError(fmt::format("checkpoint {}: the field grid differs from the scene's [fields] grid", g));
}

}  // namespace

// Access to the private state of the observers (friend of each).
class CheckpointAccess {
 public:
  static void Write(hid_t f, const FlowCounter& c) {
    const std::string g = "/flow_counter/";
    PutDoubles(f, g + "previous_y_m", c.previous_y_);
    PutInts(f, g + "near_ids", ToInts(c.near_ids_));
    std::vector<double> ct;
    std::vector<std::int64_t> cs;
    for (const Crossing& x : c.crossings_) ct.push_back(x.time_s), cs.push_back(x.sign);
    PutDoubles(f, g + "crossing_time_s", ct);
    PutInts(f, g + "crossing_sign", cs);
    std::vector<double> st, sc, se, so;
    for (const TimeSample& s : c.samples_)
      st.push_back(s.time_s), sc.push_back(s.cumulative), se.push_back(s.kinetic_energy_J), so.push_back(s.max_overlap_m);
    PutDoubles(f, g + "sample_time_s", st);
    PutDoubles(f, g + "sample_cumulative", sc);
    PutDoubles(f, g + "sample_kinetic_energy_J", se);
    PutDoubles(f, g + "sample_max_overlap_m", so);
    PutDoubles(f, g + "values",
               {c.start_time_s_, c.last_down_s_, c.clog_time_s_, c.clog_detected_s_, c.max_overlap_m_, c.net_});
    PutInts(f, g + "steps", {c.check_every_, c.sample_every_});
    PutInt(f, g + "clogged", c.clogged_ ? 1 : 0);
    PutInt(f, g + "clogs_broken", c.clogs_broken_);
    PutInt(f, g + "arch/found", c.arch_.found ? 1 : 0);
    PutInts(f, g + "arch/ids", ToInts(c.arch_.ids));
    PutDoubles(f, g + "arch/x_m", c.arch_.x_m);
    PutDoubles(f, g + "arch/y_m", c.arch_.y_m);
    PutDoubles(f, g + "arch/span_height_m", {c.arch_.span_m, c.arch_.height_m});
  }

  static void Read(hid_t f, FlowCounter* c) {
    const std::string g = "/flow_counter/";
    const std::vector<std::int64_t> steps = H5ReadInts(f, g + "steps");
    if (steps.size() != 2 || steps[0] != c->check_every_ || steps[1] != c->sample_every_)
      throw InputError("checkpoint: the flow counter's check or sample interval differs from the scene's");
    c->previous_y_ = H5ReadDoubles(f, g + "previous_y_m");
    c->near_ids_ = FromInts<std::uint32_t>(f, g + "near_ids");
    const std::vector<double> ct = H5ReadDoubles(f, g + "crossing_time_s");
    const std::vector<std::int64_t> cs = H5ReadInts(f, g + "crossing_sign");
    if (ct.size() != cs.size()) throw InputError("checkpoint: crossing times and signs differ in length");
    c->crossings_.clear();
    for (std::size_t k = 0; k < ct.size(); ++k) c->crossings_.push_back({ct[k], static_cast<int>(cs[k])});
    const std::vector<double> st = H5ReadDoubles(f, g + "sample_time_s"), sc = H5ReadDoubles(f, g + "sample_cumulative"),
                              se = H5ReadDoubles(f, g + "sample_kinetic_energy_J"),
                              so = H5ReadDoubles(f, g + "sample_max_overlap_m");
    if (sc.size() != st.size() || se.size() != st.size() || so.size() != st.size())
      throw InputError("checkpoint: the time-series arrays differ in length");
    c->samples_.clear();
    for (std::size_t k = 0; k < st.size(); ++k) c->samples_.push_back({st[k], sc[k], se[k], so[k]});
    const std::vector<double> v = H5ReadDoubles(f, g + "values");
    if (v.size() != 6) throw InputError("checkpoint /flow_counter/values: expected 6 values");
    c->start_time_s_ = v[0], c->last_down_s_ = v[1], c->clog_time_s_ = v[2], c->clog_detected_s_ = v[3],
    c->max_overlap_m_ = v[4], c->net_ = v[5];
    c->clogged_ = GetInt(f, g + "clogged") != 0;
    c->clogs_broken_ = H5Exists(f, g + "clogs_broken") ? GetInt(f, g + "clogs_broken") : 0;  // older checkpoints: none
    c->arch_.found = GetInt(f, g + "arch/found") != 0;
    c->arch_.ids = FromInts<std::uint32_t>(f, g + "arch/ids");
    c->arch_.x_m = H5ReadDoubles(f, g + "arch/x_m");
    c->arch_.y_m = H5ReadDoubles(f, g + "arch/y_m");
    const std::vector<double> sh = H5ReadDoubles(f, g + "arch/span_height_m");
    if (sh.size() != 2) throw InputError("checkpoint /flow_counter/arch/span_height_m: expected 2 values");
    c->arch_.span_m = sh[0], c->arch_.height_m = sh[1];
  }

  static void Write(hid_t f, const Reinjector& r) {
    const std::string g = "/reinjector/";
    std::ostringstream rng;
    rng << r.rng_;
    H5EnsureGroup(f, "/reinjector");
    H5SetAttribute(f, "/reinjector", "rng_mt19937_64", rng.str());
    PutDoubles(f, g + "placed_at_s", r.placed_at_s_);
    PutInts(f, g + "counts", {r.every_, r.reinjected_, r.failures_, r.failed_attempts_, r.shifted_});
  }

  static void Read(hid_t f, Reinjector* r) {
    const std::string g = "/reinjector/";
    std::istringstream rng(H5GetStringAttribute(f, "/reinjector", "rng_mt19937_64"));
    rng >> r->rng_;
    if (rng.fail()) throw InputError("checkpoint /reinjector: unreadable random generator state");
    r->placed_at_s_ = H5ReadDoubles(f, g + "placed_at_s");
    const std::vector<std::int64_t> c = H5ReadInts(f, g + "counts");
    if (c.size() != 5 || c[0] != r->every_)
      throw InputError("checkpoint /reinjector: the re-injection interval differs from the scene's");
    r->reinjected_ = c[1], r->failures_ = c[2], r->failed_attempts_ = c[3], r->shifted_ = c[4];
  }

  static void Write(hid_t f, const OrderSampler& o) {
    const std::string g = "/order/";
    std::vector<double> t, fraction, psi6;
    std::vector<std::int64_t> grains;
    for (const OrderSample& s : o.samples_)
      t.push_back(s.time_s), fraction.push_back(s.order.ordered_fraction), psi6.push_back(s.order.mean_psi6),
          grains.push_back(s.order.grains);
    PutDoubles(f, g + "time_s", t);
    PutDoubles(f, g + "ordered_fraction", fraction);
    PutDoubles(f, g + "mean_psi6", psi6);
    PutInts(f, g + "grains", grains);
    PutDoubles(f, g + "wall_s", {o.wall_s_});
    PutInts(f, g + "every", {o.every_});
  }

  static void Read(hid_t f, OrderSampler* o) {
    const std::string g = "/order/";
    const std::vector<std::int64_t> every = H5ReadInts(f, g + "every");
    if (every.size() != 1 || every[0] != o->every_)
      throw InputError("checkpoint /order: the sampling interval differs from the scene's [order] interval_s");
    const std::vector<double> t = H5ReadDoubles(f, g + "time_s"), fraction = H5ReadDoubles(f, g + "ordered_fraction"),
                              psi6 = H5ReadDoubles(f, g + "mean_psi6");
    const std::vector<std::int64_t> grains = H5ReadInts(f, g + "grains");
    if (fraction.size() != t.size() || psi6.size() != t.size() || grains.size() != t.size())
      throw InputError("checkpoint /order: the order series differ in length");
    o->samples_.clear();
    for (std::size_t k = 0; k < t.size(); ++k) o->samples_.push_back({t[k], {fraction[k], psi6[k], grains[k]}});
    const std::vector<double> wall = H5ReadDoubles(f, g + "wall_s");
    if (wall.size() != 1) throw InputError("checkpoint /order/wall_s: expected 1 value");
    o->wall_s_ = wall[0];
  }

  static void Write(hid_t f, const FieldSampler& s) {
    const std::string g = "/fields/";
    WriteAccumulator(f, "/fields/grid", *s.grid_);
    WriteAccumulator(f, "/fields/band", *s.band_);
    WriteAccumulator(f, "/fields/transition", *s.transition_);
    PutDoubles(f, g + "band_flux_per_s", s.band_flux_);
    PutDoubles(f, g + "values", {s.mean_mass_kg_, s.first_s_, s.last_s_});
    PutInts(f, g + "counts", {s.every_, s.first_step_, s.snapshots_, s.requested_ ? 1 : 0, s.requested_at_});
  }

  static void Read(hid_t f, FieldSampler* s) {
    const std::string g = "/fields/";
    const std::vector<std::int64_t> c = H5ReadInts(f, g + "counts");
    if (c.size() != 5 || c[0] != s->every_ || c[1] != s->first_step_)
      throw InputError("checkpoint /fields: the snapshot interval or start differs from the scene's [fields]");
    ReadAccumulator(f, "/fields/grid", s->grid_.get());
    ReadAccumulator(f, "/fields/band", s->band_.get());
    ReadAccumulator(f, "/fields/transition", s->transition_.get());
    s->band_flux_ = H5ReadDoubles(f, g + "band_flux_per_s");
    const std::vector<double> v = H5ReadDoubles(f, g + "values");
    if (v.size() != 3) throw InputError("checkpoint /fields/values: expected 3 values");
    s->mean_mass_kg_ = v[0], s->first_s_ = v[1], s->last_s_ = v[2];
    s->snapshots_ = static_cast<int>(c[2]);
    s->requested_ = c[3] != 0;
    s->requested_at_ = c[4];
  }
};

void WriteCheckpoint(const std::string& path, const Provenance& provenance, const CheckpointInfo& info, const Solver& solver,
                     const CheckpointObservers& observers) {
  AtomicOutput out(path, /*force=*/true);
  {
    H5File file = H5File::Create(out.temp_path());
    const hid_t f = file.id();
    WriteProvenance(f, provenance);
    H5EnsureGroup(f, "/checkpoint");
    H5SetAttribute(f, "/checkpoint", "format", kCheckpointFormat);
    H5SetAttribute(f, "/checkpoint", "scene_sha256", info.scene_sha256);
    H5SetAttribute(f, "/checkpoint", "scene_path", info.scene_path);
    PutInt(f, "/checkpoint/step", info.step);
    PutInt(f, "/checkpoint/total_steps", info.total_steps);
    PutInt(f, "/checkpoint/threads", info.threads);
    PutInt(f, "/checkpoint/trajectory_frames", info.trajectory_frames);
    PutDouble(f, "/checkpoint/time_s", info.time_s);
    PutDouble(f, "/checkpoint/dt_s", info.dt_s);
    PutDouble(f, "/checkpoint/wall_s", info.wall_s);
    WriteFill(f, info.fill);
    std::vector<double> walls;
    for (const Wall& w : info.walls) walls.insert(walls.end(), {w.x0_m, w.y0_m, w.x1_m, w.y1_m});
    H5WriteDoubles(f, "/walls", walls, {info.walls.size(), 4}, "m");
    WriteSolver(f, solver.SaveState());
    if (observers.counter) CheckpointAccess::Write(f, *observers.counter);
    if (observers.reinjector) CheckpointAccess::Write(f, *observers.reinjector);
    if (observers.sampler) CheckpointAccess::Write(f, *observers.sampler);
    if (observers.order) CheckpointAccess::Write(f, *observers.order);
    file.Close();
  }
  out.Commit();
}

CheckpointInfo ReadCheckpointInfo(const std::string& path) {
  H5File file = H5File::OpenRead(path);
  const hid_t f = file.id();
  if (!H5Exists(f, "/checkpoint") || !H5HasAttribute(f, "/checkpoint", "format"))
    throw InputError(fmt::format("{}: not a hopperflow checkpoint (no /checkpoint group)", path));
  const double format = H5GetDoubleAttribute(f, "/checkpoint", "format");
  if (format != static_cast<double>(kCheckpointFormat))
    throw InputError(fmt::format("{}: checkpoint format {} is not the format {} this hopper reads", path, format,
                                 kCheckpointFormat));
  CheckpointInfo info;
  info.scene_sha256 = H5GetStringAttribute(f, "/checkpoint", "scene_sha256");
  info.scene_path = H5GetStringAttribute(f, "/checkpoint", "scene_path");
  info.step = GetInt(f, "/checkpoint/step");
  info.total_steps = GetInt(f, "/checkpoint/total_steps");
  info.threads = static_cast<int>(GetInt(f, "/checkpoint/threads"));
  info.trajectory_frames = GetInt(f, "/checkpoint/trajectory_frames");
  info.time_s = GetDouble(f, "/checkpoint/time_s");
  info.dt_s = GetDouble(f, "/checkpoint/dt_s");
  info.wall_s = GetDouble(f, "/checkpoint/wall_s");
  info.fill = ReadFill(f);
  std::vector<hsize_t> dims;
  const std::vector<double> w = H5ReadDoubles(f, "/walls", &dims);
  if (w.size() % 4 != 0) throw InputError(fmt::format("{}: /walls is not (n, 4)", path));
  for (std::size_t k = 0; k + 3 < w.size(); k += 4) info.walls.push_back({w[k], w[k + 1], w[k + 2], w[k + 3]});
  return info;
}

SolverState ReadSolverState(const std::string& path) {
  H5File file = H5File::OpenRead(path);
  const hid_t f = file.id();
  const std::string g = "/solver/";
  SolverState s;
  s.step = GetInt(f, g + "step");
  s.rebuild_count = GetInt(f, g + "rebuild_count");
  s.contacts_step = GetInt(f, g + "contacts_step");
  s.max_overlap_m = GetDouble(f, g + "max_overlap_m");
  s.max_overlap_fraction = GetDouble(f, g + "max_overlap_fraction");
  s.need_rebuild = GetInt(f, g + "need_rebuild") != 0;
  s.record_next = GetInt(f, g + "record_next") != 0;
  for (auto& [name, v] : Arrays(s.particles).doubles) *v = H5ReadDoubles(f, g + "particles/" + name);
  s.particles.id = FromInts<std::uint32_t>(f, g + "particles/id");
  for (auto& [name, v] : Arrays(s.particles).doubles)
    if (v->size() != s.particles.id.size())
      throw InputError(fmt::format("{}: {}particles/{} has {} values for {} grains", path, g, name, v->size(),
                                   s.particles.id.size()));
  s.pair_start = FromInts<std::uint32_t>(f, g + "pair_start");
  s.pair_j = FromInts<std::uint32_t>(f, g + "pair_j");
  s.pair_spring = H5ReadDoubles(f, g + "pair_spring_m");
  s.wall_start = FromInts<std::uint32_t>(f, g + "wall_start");
  s.wall_index = FromInts<std::uint32_t>(f, g + "wall_index");
  s.wall_spring = H5ReadDoubles(f, g + "wall_spring_m");
  s.x_ref = H5ReadDoubles(f, g + "x_ref_m");
  s.y_ref = H5ReadDoubles(f, g + "y_ref_m");
  s.anchor_x = H5ReadDoubles(f, g + "anchor_x_m");
  s.anchor_y = H5ReadDoubles(f, g + "anchor_y_m");
  s.moved = FromInts<std::uint8_t>(f, g + "moved");
  return s;
}

void RestoreObservers(const std::string& path, const CheckpointObservers& observers) {
  FlowCounter* counter = observers.counter;
  Reinjector* reinjector = observers.reinjector;
  FieldSampler* sampler = observers.sampler;
  OrderSampler* order = observers.order;
  H5File file = H5File::OpenRead(path);
  const hid_t f = file.id();
  const auto check = [&](bool have, const char* group, const char* what) {
    if (have != H5Exists(f, group))
      throw InputError(fmt::format("{}: the checkpoint {} {} state but the run {}", path, have ? "has no" : "has", what,
                                   have ? "needs it" : "does not use it"));
  };
  check(counter != nullptr, "/flow_counter", "flow-counter");
  check(reinjector != nullptr, "/reinjector", "re-injection");
  check(sampler != nullptr, "/fields", "[fields]");
  check(order != nullptr, "/order", "[order]");
  if (counter) CheckpointAccess::Read(f, counter);
  if (reinjector) CheckpointAccess::Read(f, reinjector);
  if (sampler) CheckpointAccess::Read(f, sampler);
  if (order) CheckpointAccess::Read(f, order);
}

std::int64_t CopyTrajectoryFrames(const std::string& from, std::int64_t up_to_step, H5mdWriter* writer) {
  H5File file = H5File::OpenRead(from);
  const hid_t f = file.id();
  const std::vector<std::int64_t> steps = H5ReadInts(f, h5md::kPositionStep);
  const std::vector<double> times = H5ReadDoubles(f, h5md::kPositionTime);
  std::vector<hsize_t> dims;
  const std::vector<double> pos = H5ReadDoubles(f, h5md::kPositionValue, &dims);
  const std::vector<double> vel = H5ReadDoubles(f, h5md::kVelocityValue);
  const std::vector<double> spin = H5ReadDoubles(f, h5md::kSpinValue);
  const std::size_t t = steps.size();
  if (dims.size() != 3 || dims[0] != t || times.size() != t || vel.size() != pos.size() || spin.size() != t * dims[1])
    throw InputError(fmt::format("{}: not a trajectory of hopper sim (frames with positions, velocities and spins)", from));
  const std::size_t n = dims[1];
  std::vector<double> x(n), y(n), vx(n), vy(n), om(n);
  std::int64_t copied = 0;
  for (std::size_t k = 0; k < t && steps[k] <= up_to_step; ++k, ++copied) {
    for (std::size_t i = 0; i < n; ++i) {
      x[i] = pos[(k * n + i) * 2], y[i] = pos[(k * n + i) * 2 + 1];
      vx[i] = vel[(k * n + i) * 2], vy[i] = vel[(k * n + i) * 2 + 1];
      om[i] = spin[k * n + i];
    }
    writer->WriteFrame(steps[k], times[k], x, y, vx, vy, om);
  }
  return copied;
}

}  // namespace hopper::sim
