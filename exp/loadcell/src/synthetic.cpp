// Synthetic load-cell logs (see synthetic.hpp for the model). The flow and the impact force are
// integrated with 10 sub-steps per sample (explicit Euler for the first-order impact lag, exact
// sums for the mass), so the steady slope of the reading is q_kg_s to round-off.
#include "exp/loadcell/synthetic.hpp"

#include <fmt/format.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "core/error.hpp"
#include "core/units.hpp"

namespace hopper::loadcell {
namespace {

struct RngDeleter {
  void operator()(gsl_rng* r) const { gsl_rng_free(r); }
};

// 1/f noise, drift and settling (synthetic.hpp), from their own random stream so that the rest
// of the log is the same with and without them.
void AddSlowNoise(const SyntheticLoadcellOptions& o, double t_gate, double dt, std::vector<double>* reading) {
  if (o.flicker_kg == 0.0 && o.drift_kg_per_sqrt_s == 0.0 && o.settle_kg == 0.0) return;
  std::unique_ptr<gsl_rng, RngDeleter> rng(gsl_rng_alloc(gsl_rng_mt19937));
  gsl_rng_set(rng.get(), static_cast<unsigned long>((o.seed * 2654435761ull + 97) % 4294967291ull) + 1);
  std::vector<double> tau;
  for (double t = o.flicker_tau_min_s; t <= o.flicker_tau_max_s * (1 + 1e-12); t *= 2.0) tau.push_back(t);
  const double component_sd = o.flicker_kg / std::sqrt(static_cast<double>(tau.size()));
  std::vector<double> state(tau.size()), phi(tau.size()), innovation(tau.size());
  for (std::size_t k = 0; k < tau.size(); ++k) {
    phi[k] = std::exp(-dt / tau[k]);
    innovation[k] = component_sd * std::sqrt(1.0 - phi[k] * phi[k]);
    state[k] = o.flicker_kg > 0.0 ? component_sd * gsl_ran_ugaussian(rng.get()) : 0.0;  // stationary start
  }
  const double settle = o.settle_kg * (2.0 * gsl_rng_uniform(rng.get()) - 1.0);
  double walk = 0.0;
  for (std::size_t i = 0; i < reading->size(); ++i) {
    const double t = static_cast<double>(i) * dt;
    double f = 0.0;
    if (o.flicker_kg > 0.0) {
      for (std::size_t k = 0; k < tau.size(); ++k) {
        if (i > 0) state[k] = phi[k] * state[k] + innovation[k] * gsl_ran_ugaussian(rng.get());
        f += state[k];
      }
    }
    if (o.drift_kg_per_sqrt_s > 0.0 && i > 0) walk += o.drift_kg_per_sqrt_s * std::sqrt(dt) * gsl_ran_ugaussian(rng.get());
    const double s = t >= t_gate ? settle * (1.0 - std::exp(-(t - t_gate) / o.settle_tau_s)) : 0.0;
    (*reading)[i] += f + walk + s;
  }
}

}  // namespace

bool SyntheticLoadcellOptions::Validate(std::string* why) const {
  auto rule = [&](bool ok, const char* name, double v, const char* text) {
    if (!ok) *why = fmt::format("{} = {} violates {}", name, v, text);
    return ok;
  };
  return rule(q_kg_s > 0 && std::isfinite(q_kg_s), "q_kg_s", q_kg_s, "q_kg_s > 0") &&
         rule(sample_rate_hz > 0 && sample_rate_hz <= 1e5, "sample_rate_hz", sample_rate_hz, "0 < sample_rate_hz <= 1e5") &&
         rule(resolution_kg >= 0, "resolution_kg", resolution_kg, "resolution_kg >= 0") &&
         rule(gate_open_s >= 0, "gate_open_s", gate_open_s, "gate_open_s >= 0") &&
         rule(steady_s > 0, "steady_s", steady_s, "steady_s > 0") &&
         rule(drain_s >= 0, "drain_s", drain_s, "drain_s >= 0") &&
         rule(record_after_s >= 0, "record_after_s", record_after_s, "record_after_s >= 0") &&
         rule(start_tau_s > 0, "start_tau_s", start_tau_s, "start_tau_s > 0") &&
         rule(impact_tau_s > 0, "impact_tau_s", impact_tau_s, "impact_tau_s > 0") &&
         rule(first_impact_tau_s > 0, "first_impact_tau_s", first_impact_tau_s, "first_impact_tau_s > 0") &&
         rule(white_noise_kg >= 0, "white_noise_kg", white_noise_kg, "white_noise_kg >= 0") &&
         rule(vibration_kg >= 0, "vibration_kg", vibration_kg, "vibration_kg >= 0") &&
         rule(vibration_tau_s > 0, "vibration_tau_s", vibration_tau_s, "vibration_tau_s > 0") &&
         rule(n_spikes >= 0, "n_spikes", n_spikes, "n_spikes >= 0") &&
         rule(spike_max_kg >= 5e-3, "spike_max_kg", spike_max_kg, "spike_max_kg >= 0.005") &&
         rule(n_knocks >= 0, "n_knocks", n_knocks, "n_knocks >= 0") &&
         rule(n_gaps >= 0, "n_gaps", n_gaps, "n_gaps >= 0") && rule(gap_s >= 0, "gap_s", gap_s, "gap_s >= 0") &&
         rule(n_pauses >= 0 && n_pauses <= 5, "n_pauses", n_pauses, "0 <= n_pauses <= 5") &&
         rule(pause_s > 0, "pause_s", pause_s, "pause_s > 0") &&
         rule(flicker_kg >= 0, "flicker_kg", flicker_kg, "flicker_kg >= 0") &&
         rule(flicker_tau_min_s > 0, "flicker_tau_min_s", flicker_tau_min_s, "flicker_tau_min_s > 0") &&
         rule(flicker_tau_max_s >= flicker_tau_min_s, "flicker_tau_max_s", flicker_tau_max_s,
              "flicker_tau_max_s >= flicker_tau_min_s") &&
         rule(drift_kg_per_sqrt_s >= 0, "drift_kg_per_sqrt_s", drift_kg_per_sqrt_s, "drift_kg_per_sqrt_s >= 0") &&
         rule(settle_kg >= 0, "settle_kg", settle_kg, "settle_kg >= 0") &&
         rule(settle_tau_s > 0, "settle_tau_s", settle_tau_s, "settle_tau_s > 0") &&
         rule(rate_trend >= 0 && rate_trend < 1, "rate_trend", rate_trend, "0 <= rate_trend < 1") &&
         rule(rate_wobble >= 0 && rate_wobble + rate_trend < 1, "rate_wobble", rate_wobble,
              "0 <= rate_wobble < 1 - rate_trend (the rate stays positive)") &&
         rule(rate_wobble_period_s > 0, "rate_wobble_period_s", rate_wobble_period_s, "rate_wobble_period_s > 0") &&
         rule(steady_s >= 8.0 + (n_pauses + 1) * 4.0, "steady_s", steady_s,
              "steady_s >= 8 + 4 (n_pauses + 1) (room for the artefacts)");
}

LoadcellLog GenerateSyntheticLog(const SyntheticLoadcellOptions& o, SyntheticLoadcellTruth* truth_out) {
  std::string why;
  if (!o.Validate(&why)) throw InputError("synthetic load cell: " + why);
  std::unique_ptr<gsl_rng, RngDeleter> rng(gsl_rng_alloc(gsl_rng_mt19937));
  gsl_rng_set(rng.get(), static_cast<unsigned long>(o.seed % 4294967291ull) + 1);
  auto uniform = [&](double a, double b) { return a + (b - a) * gsl_rng_uniform(rng.get()); };

  SyntheticLoadcellTruth truth;
  truth.q_kg_s = o.q_kg_s;
  truth.gate_open_s = o.gate_open_s;
  // A drifting flow rate (synthetic.hpp), from its own random stream so that the rest of the
  // log is the same with and without it.
  if (o.rate_trend > 0.0 || o.rate_wobble > 0.0) {
    std::unique_ptr<gsl_rng, RngDeleter> drift_rng(gsl_rng_alloc(gsl_rng_mt19937));
    gsl_rng_set(drift_rng.get(), static_cast<unsigned long>((o.seed * 40503ull + 7919) % 4294967291ull) + 1);
    truth.rate_trend_kg_s2 = o.q_kg_s * o.rate_trend * (2.0 * gsl_rng_uniform(drift_rng.get()) - 1.0) / o.steady_s;
    truth.rate_wobble_kg_s = o.q_kg_s * o.rate_wobble;
    truth.rate_wobble_period_s = o.rate_wobble_period_s;
    truth.rate_wobble_phase = 2.0 * kPi * gsl_rng_uniform(drift_rng.get());
  }
  truth.rate_center_s = o.gate_open_s + 0.5 * o.steady_s;
  // Pauses: evenly spread over the steady part, with jitter, away from its ends.
  const double t_gate = o.gate_open_s;
  for (int k = 0; k < o.n_pauses; ++k) {
    const double slot = o.steady_s / (o.n_pauses + 1);
    const double start = t_gate + slot * (k + 1) + uniform(-0.2, 0.2) * slot + k * o.pause_s;
    truth.pauses.push_back({start, start + o.pause_s});
  }
  truth.drain_start_s = t_gate + o.steady_s + o.n_pauses * o.pause_s;
  truth.flow_end_s = truth.drain_start_s + o.drain_s;
  const double t_total = truth.flow_end_s + o.record_after_s;

  // Flow rate at time t (before the drain and pause effects: build-up after gate and pauses).
  auto flow = [&](double t) {
    if (t < t_gate) return 0.0;
    double since = t - t_gate;
    for (const TimeInterval& p : truth.pauses) {
      if (t >= p.start_s && t < p.end_s) return 0.0;
      if (t >= p.end_s) since = std::min(since, t - p.end_s);
    }
    double q = SteadyRate(truth, t) * (1.0 - std::exp(-since / o.start_tau_s));
    if (t >= truth.drain_start_s) q *= std::max(0.0, 1.0 - (t - truth.drain_start_s) / std::max(o.drain_s, 1e-9));
    if (o.drain_s == 0.0 && t >= truth.drain_start_s) q = 0.0;
    return q;
  };

  const double dt = 1.0 / o.sample_rate_hz;
  const std::size_t n = static_cast<std::size_t>(std::floor(t_total / dt)) + 1;
  constexpr int kSub = 10;
  const double h = dt / kSub;
  // Knocks inside the steady part, not in a pause.
  for (int k = 0; k < o.n_knocks; ++k) truth.knock_times_s.push_back(uniform(t_gate + 3.0, truth.drain_start_s - 3.0));
  // Gaps inside the steady part.
  for (int k = 0; k < o.n_gaps; ++k) {
    const double a = uniform(t_gate + 3.0, truth.drain_start_s - 3.0 - o.gap_s);
    truth.gaps.push_back({a, a + o.gap_s});
  }

  LoadcellLog log;
  log.source = fmt::format("synthetic(seed={})", o.seed);
  log.time_column = "time_s";
  log.mass_column = "mass_g";
  log.time_unit.assign(1, 's');  // (assign: GCC 12 warns falsely on a one-character literal here)
  log.mass_unit.assign(1, 'g');
  std::vector<double> reading(n);
  double mass = 0.0, impact = 0.0, vib = 0.0;
  const double phi = std::exp(-dt / o.vibration_tau_s);
  const double innovation = o.vibration_kg * std::sqrt(1.0 - phi * phi);
  vib = o.vibration_kg * gsl_ran_ugaussian(rng.get());
  for (std::size_t i = 0; i < n; ++i) {
    const double t = i * dt;
    if (i > 0) {
      for (int s = 0; s < kSub; ++s) {
        const double ts = t - dt + (s + 0.5) * h;
        const double q = flow(ts);
        mass += q * h;
        impact += h * (o.impact_kg * q / o.q_kg_s - impact) / o.impact_tau_s;
      }
      vib = phi * vib + innovation * gsl_ran_ugaussian(rng.get());
    }
    double r = o.tare_kg + mass + impact + vib + o.white_noise_kg * gsl_ran_ugaussian(rng.get());
    if (t >= t_gate) r += o.first_impact_kg * std::exp(-(t - t_gate) / o.first_impact_tau_s);
    for (double tk : truth.knock_times_s)
      if (t >= tk) r += o.knock_kg * std::exp(-(t - tk) / 0.15) * std::sin(2.0 * kPi * 8.0 * (t - tk));
    reading[i] = r;
  }
  AddSlowNoise(o, t_gate, dt, &reading);
  for (int k = 0; k < o.n_spikes; ++k) {
    const std::size_t i = static_cast<std::size_t>(gsl_rng_uniform_int(rng.get(), static_cast<unsigned long>(n - 1)));
    const double a = (gsl_rng_uniform(rng.get()) < 0.5 ? -1.0 : 1.0) * uniform(5e-3, o.spike_max_kg);
    const int len = 1 + static_cast<int>(gsl_rng_uniform_int(rng.get(), 2));
    for (int l = 0; l < len && i + l < n; ++l) reading[i + l] += a;
    truth.spike_times_s.push_back(i * dt);
  }
  for (std::size_t i = 0; i < n; ++i) {
    const double t = i * dt;
    bool dropped = false;
    for (const TimeInterval& g : truth.gaps) dropped = dropped || (t > g.start_s && t < g.end_s);
    if (dropped) continue;
    const double r = o.resolution_kg > 0 ? o.resolution_kg * std::round(reading[i] / o.resolution_kg) : reading[i];
    // Time stamps rounded to 1 ms as a lab logger writes them.
    log.time_s.push_back(std::round(t * 1e3) / 1e3);
    log.mass_kg.push_back(r);
    log.line.push_back(static_cast<std::int64_t>(log.time_s.size()) + 1);
  }
  log.median_interval_s = dt;
  if (truth_out) *truth_out = truth;
  return log;
}

double SteadyRate(const SyntheticLoadcellTruth& truth, double t) {
  double q = truth.q_kg_s + truth.rate_trend_kg_s2 * (t - truth.rate_center_s);
  if (truth.rate_wobble_kg_s != 0.0)
    q += truth.rate_wobble_kg_s * std::sin(2.0 * kPi * (t - truth.gate_open_s) / truth.rate_wobble_period_s + truth.rate_wobble_phase);
  return q;
}

double MeanSteadyRate(const SyntheticLoadcellTruth& truth, const std::vector<TimeInterval>& segments) {
  // Integral of SteadyRate over each segment, divided by their total length.
  double mass = 0.0, time = 0.0;
  for (const TimeInterval& s : segments) {
    const double a = s.start_s, b = s.end_s;
    const double ca = a - truth.rate_center_s, cb = b - truth.rate_center_s;
    mass += truth.q_kg_s * (b - a) + 0.5 * truth.rate_trend_kg_s2 * (cb * cb - ca * ca);
    if (truth.rate_wobble_kg_s != 0.0) {
      const double w = 2.0 * kPi / truth.rate_wobble_period_s;
      mass += truth.rate_wobble_kg_s / w *
              (std::cos(w * (a - truth.gate_open_s) + truth.rate_wobble_phase) -
               std::cos(w * (b - truth.gate_open_s) + truth.rate_wobble_phase));
    }
    time += b - a;
  }
  return time > 0.0 ? mass / time : truth.q_kg_s;
}

std::string FormatLoadcellCsv(const LoadcellLog& log, const LogFormat& f, const std::vector<std::string>& comments) {
  HOPPER_CHECK(f.decimal == '.' || f.delimiter != ',') << "decimal ',' with delimiter ','";
  const std::string eol = f.crlf ? "\r\n" : "\n";
  std::string out;
  out.reserve(log.size() * 16 + 256);
  if (f.bom) out += "\xEF\xBB\xBF";
  for (const std::string& c : comments) {
    out += "# ";
    out += c;
    out += eol;
  }
  const std::string delim(1, f.delimiter);
  const char* mass_name = f.mass_unit == "N" ? "force" : "mass";
  if (f.bracket_units)
    out += fmt::format("t [{}]{}{} [{}]", f.time_unit, delim, mass_name, f.mass_unit);
  else
    out += fmt::format("time_{}{}{}_{}", f.time_unit, delim, mass_name, f.mass_unit);
  out += eol;
  std::string row;
  for (std::size_t i = 0; i < log.size(); ++i) {
    const double t = log.time_s[i];
    const double m = log.mass_kg[i];
    std::string ts = f.time_unit == "ms" ? fmt::format("{:.0f}", t * 1e3) : fmt::format("{:.3f}", t);
    std::string ms;
    if (f.mass_unit == "g") ms = fmt::format("{:.0f}", m * 1e3);
    else if (f.mass_unit == "kg") ms = fmt::format("{:.3f}", m);
    else if (f.mass_unit == "N") ms = fmt::format("{:.5f}", m * f.gravity_m_s2);
    else HOPPER_CHECK(false) << "unknown mass unit " << f.mass_unit;
    if (f.decimal == ',') {
      std::replace(ts.begin(), ts.end(), '.', ',');
      std::replace(ms.begin(), ms.end(), '.', ',');
    }
    row.clear();
    row += ts;
    row += delim;
    row += ms;
    row += eol;
    out += row;
  }
  for (int k = 0; k < f.trailing_blank_lines; ++k) out += eol;
  return out;
}

}  // namespace hopper::loadcell
