// Synthetic load-cell logs with a known flow rate (trackpy artificial.py).
//
// Model of the reading r(t) of a container on a force sensor, expressed as mass [kg]:
//   r(t) = tare + M(t) + I(t) + knock(t) + v(t) + w(t),  quantised to `resolution_kg`,
//   dM/dt = q(t)                      mass in the container; q = q_kg_s in the steady part,
//                                     q(t) = Q (1 - exp(-(t - t_gate)/start_tau_s)) after the gate opens
//                                     (and after every pause), 0 during a pause, linear to 0 over
//                                     drain_s when the hopper drains;
//   dI/dt = (impact_kg q/Q - I)/impact_tau_s + first impact  impact force of the falling grains
//                                     (a constant offset while the flow is steady), plus the larger
//                                     impulse of the first grains, first_impact_kg exp(-(t - t_gate)/tau1);
//   v: AR(1) vibration of the container (stationary sd vibration_kg, correlation time vibration_tau_s);
//   w: white electronic noise (sd white_noise_kg); knock: a damped 8 Hz oscillation;
//   spikes: n_spikes glitches of 1-2 samples, amplitude uniform in +-[5 g, spike_max_kg];
//   gaps: n_gaps runs of dropped samples of gap_s each, inside the steady part.
// Slowly varying noise (off by default; drawn from a second MT19937 stream seeded from `seed`,
// so switching it on adds it to the same log):
//   f: 1/f ("flicker") noise of stationary sd flicker_kg: the sum of K AR(1) processes with time
//      constants tau_k = flicker_tau_min_s 2^k up to flicker_tau_max_s, each of variance
//      flicker_kg^2 / K. A Lorentzian 2 tau s^2 / (1 + (2 pi f tau)^2) per octave of tau gives,
//      summed over the ladder (uniform in ln tau), S(f) ~ 1/f between 1/(2 pi tau_max) and
//      1/(2 pi tau_min);
//   drift: a random walk of the reading, sd drift_kg_per_sqrt_s sqrt(t) (a drifting sensor);
//   settle: a container settling on the sensor after the gate opens, A (1 - exp(-(t - t_gate) /
//      settle_tau_s)), A uniform in +-settle_kg per log.
// They have zero mean over many logs, so the true steady slope stays q_kg_s on average; a single
// log's slope carries their realisation (the error estimate must cover it).
// The true steady slope is exactly q_kg_s (the impact offset is constant there). Flow-rate
// fluctuations at the grain scale are not modelled (the noise is stationary in the reading).
// Random numbers: GSL's MT19937 and Gaussian/uniform routines, so a seed gives the same log on
// every platform.
//
//   hopper::loadcell::SyntheticLoadcellOptions o;  o.q_kg_s = 15.6e-3;  o.seed = 7;
//   hopper::loadcell::SyntheticLoadcellTruth truth;
//   hopper::loadcell::LoadcellLog log = hopper::loadcell::GenerateSyntheticLog(o, &truth);
//   std::string csv = hopper::loadcell::FormatLoadcellCsv(log, hopper::loadcell::LogFormat{}, {"synthetic"});
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/units.hpp"
#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/log_reader.hpp"

namespace hopper::loadcell {

struct SyntheticLoadcellOptions {
  double q_kg_s = 15.6e-3;          // true steady flow rate
  double sample_rate_hz = 50.0;
  double resolution_kg = 1e-3;      // quantisation step of the reading
  double tare_kg = 0.2473;          // empty container + offset
  double gate_open_s = 2.0;         // the flow starts
  double steady_s = 20.0;           // from the gate opening to the start of the drain (pauses excluded)
  double drain_s = 1.5;             // the flow falls linearly to 0 over this time
  double record_after_s = 2.0;      // recording after the flow has ended
  double start_tau_s = 0.15;
  double impact_kg = 2.5e-3;        // impact force during steady flow, as F/g
  double impact_tau_s = 0.3;
  double first_impact_kg = 6e-3;
  double first_impact_tau_s = 0.1;
  double white_noise_kg = 0.3e-3;
  double vibration_kg = 0.5e-3;
  double vibration_tau_s = 0.2;
  int n_spikes = 4;
  double spike_max_kg = 40e-3;
  int n_knocks = 1;
  double knock_kg = 15e-3;
  int n_gaps = 1;
  double gap_s = 0.4;
  int n_pauses = 0;
  double pause_s = 1.5;
  double flicker_kg = 0.0;          // sd of the 1/f noise (0 = none)
  double flicker_tau_min_s = 0.1;   // shortest and longest time constants of its AR(1) ladder
  double flicker_tau_max_s = 100.0;
  double drift_kg_per_sqrt_s = 0.0; // random-walk drift of the reading
  double settle_kg = 0.0;           // largest amplitude of the container settling
  double settle_tau_s = 5.0;
  // A drifting flow rate (off by default; its own random stream): q(t) = q_kg_s (1 + s (t - t_c) /
  // steady_s + rate_wobble sin(2 pi (t - t_gate) / rate_wobble_period_s + phi)), t_c the middle of
  // the steady part, s uniform in +-rate_trend and phi uniform in [0, 2 pi) per log. The impact
  // force follows q. The truth is then the mean rate over the fitted window (MeanSteadyRate).
  double rate_trend = 0.0;          // largest relative change of the rate over the steady part
  double rate_wobble = 0.0;         // relative amplitude of a slow oscillation of the rate
  double rate_wobble_period_s = 30.0;
  std::uint64_t seed = 1;

  bool Validate(std::string* why) const;
};

struct SyntheticLoadcellTruth {
  double q_kg_s = 0.0;               // steady rate (at rate_center_s when the rate drifts)
  double rate_trend_kg_s2 = 0.0;     // dq/dt of a drifting rate
  double rate_center_s = 0.0;
  double rate_wobble_kg_s = 0.0, rate_wobble_period_s = 1.0, rate_wobble_phase = 0.0;
  double gate_open_s = 0.0;
  double drain_start_s = 0.0;
  double flow_end_s = 0.0;
  std::vector<TimeInterval> pauses;  // flow stopped
  std::vector<TimeInterval> gaps;    // samples dropped
  std::vector<double> spike_times_s;
  std::vector<double> knock_times_s;
};

// Throws InputError for invalid options. `truth` may be null.
LoadcellLog GenerateSyntheticLog(const SyntheticLoadcellOptions& options, SyntheticLoadcellTruth* truth);

// The steady flow rate at time t (before the build-up, pauses and drain), and its mean over
// `segments` (integral over them / their total length): the truth for a drifting rate.
double SteadyRate(const SyntheticLoadcellTruth& truth, double t);
double MeanSteadyRate(const SyntheticLoadcellTruth& truth, const std::vector<TimeInterval>& segments);

// How a log is written as text.
struct LogFormat {
  char delimiter = ',';
  char decimal = '.';
  std::string time_unit = "s";   // "s" (3 decimals) or "ms" (integers)
  std::string mass_unit = "g";   // "g" (integers), "kg" (3 decimals) or "N" (5 decimals, F = m g)
  bool bracket_units = false;    // "t [ms]" / "mass [kg]" instead of time_s / mass_g
  bool bom = false;              // UTF-8 byte-order mark
  bool crlf = false;             // CRLF line ends
  int trailing_blank_lines = 0;
  double gravity_m_s2 = kStandardGravity_m_s2;  // for "N"
};

// Text of a log: '#' comment lines, a header, one row per sample.
std::string FormatLoadcellCsv(const LoadcellLog& log, const LogFormat& format, const std::vector<std::string>& comments);

}  // namespace hopper::loadcell
