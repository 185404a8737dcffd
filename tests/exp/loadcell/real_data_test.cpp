// Load-cell logs as they really come, on synthetic logs with known truth (exp/loadcell/synthetic.hpp):
// clean low-noise logs whose local rates are whole numbers of g/s (the 1 g resolution), slowly
// varying noise (1/f, drift, a settling container) against the 95 % interval, and logs whose
// last line was cut by the logger. The figures printed here are the ones in docs/loadcell.md.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "core/error.hpp"
#include "core/log.hpp"
#include "exp/loadcell/campaign.hpp"
#include "exp/loadcell/flow_rate.hpp"
#include "exp/loadcell/log_reader.hpp"
#include "exp/loadcell/synthetic.hpp"
#include "synthetic_estimate.hpp"
#include "test_util.hpp"

namespace hopper::loadcell {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

// A clean log: no spikes, knocks, gaps or pauses; `noise_kg` sets both the white noise and the
// vibration (0: a pure 1 g staircase apart from the impact transients).
SyntheticLoadcellOptions Clean(std::uint64_t seed, double q_kg_s, double noise_kg) {
  SyntheticLoadcellOptions o;
  o.seed = seed;
  o.q_kg_s = q_kg_s;
  o.n_spikes = 0;
  o.n_knocks = 0;
  o.n_gaps = 0;
  o.white_noise_kg = noise_kg;
  o.vibration_kg = noise_kg;
  o.steady_s = 16.0;
  return o;
}

TEST(CleanLogs, AcceptedOver2To60GramsPerSecond) {
  // 20 rates log-spaced over 2-60 g/s x 3 noise levels (0, 0.05 g, 0.15 g at 1 g resolution):
  // every log above 3 g/s accepted (below, accepted or clearly rejected), the window inside the true steady part (after the gate transient, before
  // the drain) and covering it up to the edge margins, Q within 4 of its standard errors.
  constexpr int kRates = 20;
  const double noise_levels[] = {0.0, 0.05e-3, 0.15e-3};
  int accepted = 0, total = 0, within = 0, covered = 0;
  double worst_start = 0.0, worst_end = 0.0;
  for (int k = 0; k < kRates; ++k) {
    const double q = 2e-3 * std::pow(30.0, static_cast<double>(k) / (kRates - 1));
    for (int level = 0; level < 3; ++level) {
      ++total;
      const SyntheticLoadcellOptions o = Clean(test::Seed() * 100 + 3 * k + level, q, noise_levels[level]);
      const SyntheticEstimate estimate = EstimateSyntheticLog(o);
      if (!estimate.rejected.empty()) {
        // Below 3 g/s the local rate needs a 4 s window whose ramps at the gate and the drain
        // take half of a 16 s log: a clear rejection is allowed there, nowhere else.
        EXPECT_LT(q, 3e-3) << "q " << q * 1e3 << " g/s, noise " << noise_levels[level] * 1e3 << " g: " << estimate.rejected;
        EXPECT_THAT(estimate.rejected, ::testing::HasSubstr("no usable steady part"));
        std::fprintf(stderr, "rejected: q %.3f g/s, noise %.2f g\n", q * 1e3, noise_levels[level] * 1e3);
        continue;
      }
      const SyntheticLoadcellTruth& truth = estimate.truth;
      const FlowRateResult& r = estimate.result;
      ++accepted;
      // Steady part of the generator: from the gate (+ build-up and impact transient, ~1 s) to the
      // drain. The window may lose the edge margin, half a rate window and the transient at each end.
      const double lost_start = r.window_start_s - truth.gate_open_s;
      const double lost_end = truth.drain_start_s - r.window_end_s;
      worst_start = std::max(worst_start, lost_start);
      worst_end = std::max(worst_end, lost_end);
      EXPECT_GT(lost_start, 0.5) << "q " << q * 1e3;
      EXPECT_GT(lost_end, 0.0) << "q " << q * 1e3;
      EXPECT_LT(lost_start, 0.75 + r.rate_window_used_s + 1.5) << "q " << q * 1e3;
      EXPECT_LT(lost_end, 0.75 + r.rate_window_used_s + 1.5) << "q " << q * 1e3;
      EXPECT_EQ(r.segments.size(), 1u) << "q " << q * 1e3 << " g/s: false breaks in a clean log";
      if (std::abs(r.q_kg_s - q) <= 4.0 * r.q_se_kg_s) ++within;
      if (r.q_ci95_low_kg_s <= q && q <= r.q_ci95_high_kg_s) ++covered;
      EXPECT_NEAR(r.q_kg_s, q, 4.0 * r.q_se_kg_s) << "q " << q * 1e3;
    }
  }
  std::fprintf(stderr, "clean logs 2-60 g/s: %d of %d accepted, %d with |Q - q| <= 4 SE, 95 %% interval covers q in %d; "
               "window loses at most %.2f s after the gate and %.2f s before the drain\n", accepted, total, within, covered,
               worst_start, worst_end);
  EXPECT_GE(accepted, total - 3);
}


// Coverage of the 95 % interval over `runs` logs with the standard artefacts of the existing
// tests (tare, transients, spikes, a knock, a gap) plus the slow noise that `slow` sets. The
// truth is the generator's mean flow rate over the fitted segments (MeanSteadyRate: q itself
// unless the rate drifts); a wandering or settling reading is an error of the reading, so the
// truth stays q.
struct Coverage {
  int runs = 0, covered = 0, widened = 0, wander = 0, trend = 0, flagged = 0, rejected = 0;
  std::vector<double> half_width;  // of the interval, relative to Q
  double fraction() const { return runs > 0 ? static_cast<double>(covered) / runs : 0.0; }
};
template <typename Slow>
Coverage MeasureCoverage(int runs, std::uint64_t seed0, Slow slow) {
  Coverage c;
  for (int k = 0; k < runs; ++k) {
    SyntheticLoadcellOptions o;
    o.seed = seed0 + k;
    o.q_kg_s = 8e-3 + 32e-3 * static_cast<double>(k % 17) / 16.0;
    o.steady_s = 16.0;
    slow(&o);
    const SyntheticEstimate estimate = EstimateSyntheticLog(o);
    if (!estimate.rejected.empty()) {
      std::fprintf(stderr, "rejected: %s\n", estimate.rejected.c_str());
      ++c.rejected;
      continue;
    }
    const SyntheticLoadcellTruth& truth = estimate.truth;
    const FlowRateResult& r = estimate.result;
    ++c.runs;
    const double q = MeanSteadyRate(truth, r.segments);
    if (r.q_ci95_low_kg_s <= q && q <= r.q_ci95_high_kg_s) ++c.covered;
    c.half_width.push_back(0.5 * (r.q_ci95_high_kg_s - r.q_ci95_low_kg_s) / r.q_kg_s);
    if (std::find(r.flags.begin(), r.flags.end(), "error_widened") != r.flags.end()) ++c.widened;
    if (r.wander_in_error) ++c.wander;
    if (r.trend_allowance) ++c.trend;
    if (std::find(r.flags.begin(), r.flags.end(), "rate_trend") != r.flags.end()) ++c.flagged;
  }
  return c;
}

// Under AddressSanitizer (test::UnderAddressSanitizer) the 1000-log coverage cases take ~10 times
// longer: there every case uses 200 logs (the memory safety of the same code is checked as well)
// with bars that allow for their binomial scatter (+-2 %).

// Logs per coverage case: 1000 for the slowly varying noise of the reading (1/f, random walk,
// settling: the binomial error of a coverage near 0.92 is then +-0.9 %), 200 for the others;
// HOPPER_LOADCELL_COVERAGE_LOGS sets both.
int CoverageLogs(int release_default) {
  const char* env = std::getenv("HOPPER_LOADCELL_COVERAGE_LOGS");
  if (env) return std::max(10, std::atoi(env));
  return test::UnderAddressSanitizer() ? 200 : release_default;
}

// Binomial standard error of a coverage fraction.
double CoverageSe(const Coverage& c) { return std::sqrt(c.fraction() * (1.0 - c.fraction()) / std::max(c.runs, 1)); }

TEST(SlowNoise, IntervalCoversTheTruthWith1OverFNoiseAndDrift) {
  // ~3 s of CPU in the Release build (3 x 1000 + 3 x 200 logs).
  const int n_slow = CoverageLogs(1000), n = CoverageLogs(200);
  const std::uint64_t seed = test::Seed() * 1000;
  const Coverage flicker = MeasureCoverage(n_slow, seed, [](SyntheticLoadcellOptions* o) { o->flicker_kg = 1.0e-3; });
  const Coverage walk = MeasureCoverage(n_slow, seed + 5000, [](SyntheticLoadcellOptions* o) { o->drift_kg_per_sqrt_s = 0.3e-3; });
  const Coverage trend = MeasureCoverage(n, seed + 10000, [](SyntheticLoadcellOptions* o) { o->rate_trend = 0.05; });
  const Coverage wobble = MeasureCoverage(n, seed + 15000, [](SyntheticLoadcellOptions* o) {
    o->rate_wobble = 0.03;
    o->rate_wobble_period_s = 20.0;
  });
  const Coverage settle = MeasureCoverage(n_slow, seed + 20000, [](SyntheticLoadcellOptions* o) { o->settle_kg = 3e-3; });
  const Coverage standard = MeasureCoverage(n, seed + 25000, [](SyntheticLoadcellOptions*) {});
  for (const auto& [name, c] :
       {std::pair{"1/f noise 1 g", flicker}, std::pair{"random walk 0.3 g/sqrt(s)", walk}, std::pair{"rate trend +-5 %", trend},
        std::pair{"rate wobble 3 %, 20 s", wobble}, std::pair{"settling +-3 g, 5 s", settle}, std::pair{"standard noise", standard}})
  {
    std::vector<double> w = c.half_width;
    std::sort(w.begin(), w.end());
    std::fprintf(stderr, "%-26s coverage %.3f +- %.3f of %d logs (%d rejected), error widened in %d (by the wander in %d), "
                 "rate change allowed for in %d (flagged in %d), median half-width %.3f %%\n", name, c.fraction(),
                 CoverageSe(c), c.runs, c.rejected, c.widened, c.wander, c.trend, c.flagged,
                 w.empty() ? 0.0 : 100.0 * w[w.size() / 2]);
  }
  // Before the variance-ratio test: 0.755 (1/f), 0.565 (walk), 0.595 (settling); with it and the
  // trend allowance: 0.949, 0.896, 0.873 (1000 logs); with the wander of the reading in the
  // error as well: 0.963, 0.931, 0.909 (docs/loadcell.md). The bar is 0.90 for the slow
  // noise of the reading; the Release figures have +-0.9 %, under ASan (200 logs) +-2 %.
  const double slow_bar = test::UnderAddressSanitizer() && !std::getenv("HOPPER_LOADCELL_COVERAGE_LOGS") ? 0.86 : 0.90;
  EXPECT_GE(flicker.fraction(), slow_bar);
  EXPECT_GE(walk.fraction(), slow_bar);
  EXPECT_GE(settle.fraction(), slow_bar);
  EXPECT_GE(trend.fraction(), 0.95);
  EXPECT_GE(wobble.fraction(), 0.95);
  EXPECT_GE(standard.fraction(), 0.90);
  // How often the wander term is what widened the error is printed, not asserted: with 200 logs
  // each it did so on 50 random-walk logs and on 60 with the standard noise (seed 20261212), so it
  // does not single out the logs with a wander; the coverage above is what it is for.
  // The allowance is not a blanket widening: it acts on a minority of logs with the standard
  // noise (44 % of 1000), and the flag "rate_trend" (|z| > 2) on few (6 %; 8-9 % of 200 with
  // seeds 7 and 99).
  EXPECT_LT(standard.trend, standard.runs / 2);
  EXPECT_LT(standard.flagged, standard.runs / 8);
}

TEST(SlowNoise, WanderOfTheReadingIsEstimatedWithoutBias) {
  // The diffusion of a random walk of the reading, read off the residual variogram, against the
  // generator's s_w^2 = (0.3 g/sqrt(s))^2 = 0.09 g^2/s, averaged over 200 logs (the estimate of one
  // log is noisy, and 0 when its variogram slopes down). Measured: 0.071 g^2/s, 21 % low (on an
  // ideal walk plus white noise, one run, no steady-window selection, the same estimator is
  // unbiased; the shortfall here is not explained yet), and 0.004 g^2/s without a walk.
  const int n = 200;
  double with_walk = 0.0, without = 0.0;
  for (int k = 0; k < n; ++k) {
    SyntheticLoadcellOptions o;
    o.seed = test::Seed() * 1000 + 30000 + k;
    o.q_kg_s = 8e-3 + 32e-3 * static_cast<double>(k % 17) / 16.0;
    o.steady_s = 16.0;
    o.n_knocks = 0;
    o.white_noise_kg = 0.3e-3;
    o.vibration_kg = 0.0;
    without += EstimateFlowRate(GenerateSyntheticLog(o, nullptr), FlowRateOptions{}).wander_kg2_per_s / n;
    o.drift_kg_per_sqrt_s = 0.3e-3;
    with_walk += EstimateFlowRate(GenerateSyntheticLog(o, nullptr), FlowRateOptions{}).wander_kg2_per_s / n;
  }
  std::fprintf(stderr, "wander diffusion: %.4f g^2/s with a 0.09 g^2/s random walk, %.4f g^2/s without\n", with_walk * 1e6,
               without * 1e6);
  EXPECT_GT(with_walk, 0.6 * 0.09e-6);
  EXPECT_LT(with_walk, 1.2 * 0.09e-6);
  EXPECT_LT(without, 0.1 * 0.09e-6);
}


std::string InputErrorOf(const std::string& text, const ReadOptions& o) {
  try {
    ParseLoadcellLog(text, "log.csv", o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Units, AnOptionThatContradictsTheHeaderIsAnErrorNamingBoth) {
  // A log in ms read with --time-unit s gave Q 1000 times too small without a word.
  SyntheticLoadcellOptions so;
  so.seed = test::Seed();
  const LoadcellLog truth = GenerateSyntheticLog(so, nullptr);
  LogFormat f;
  f.time_unit = "ms";
  const std::string ms = FormatLoadcellCsv(truth, f, {});
  ReadOptions o;
  o.time_unit = "s";
  EXPECT_THAT(InputErrorOf(ms, o), AllOf(HasSubstr("log.csv:1"), HasSubstr("--time-unit s"), HasSubstr("\"ms\""),
                                         HasSubstr("\"time_ms\"")));
  o.time_unit = "ms";  // agreeing with the header: fine
  EXPECT_EQ(InputErrorOf(ms, o), "");
  f = LogFormat{};
  f.mass_unit = "N";
  const std::string newton = FormatLoadcellCsv(truth, f, {});
  o = ReadOptions{};
  o.mass_unit = "g";
  EXPECT_THAT(InputErrorOf(newton, o), AllOf(HasSubstr("--mass-unit g"), HasSubstr("\"N\""), HasSubstr("\"force_N\"")));
  f = LogFormat{};
  f.mass_unit = "kg";
  f.bracket_units = true;
  o.mass_unit = "g";
  EXPECT_THAT(InputErrorOf(FormatLoadcellCsv(truth, f, {}), o), AllOf(HasSubstr("--mass-unit g"), HasSubstr("\"kg\"")));
  // Long spellings in the header are units, and an option spelled differently but equal agrees.
  const std::string text = "time (seconds),weight [grams]\n0.00,100\n0.02,101\n0.04,102\n";
  o = ReadOptions{};
  o.min_samples = 3;
  o.time_unit = "s";
  o.mass_unit = "g";
  const LoadcellLog log = ParseLoadcellLog(text, "log.csv", o);
  EXPECT_DOUBLE_EQ(log.mass_kg[2], 0.102);
  EXPECT_DOUBLE_EQ(log.time_s[1], 0.02);
  o.time_unit = "ms";
  EXPECT_THAT(InputErrorOf(text, o), AllOf(HasSubstr("--time-unit ms"), HasSubstr("\"seconds\"")));
}

void WriteFile(const std::string& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

TEST(Units, GivenPerRunInTomlAndCsvManifests) {
  // Two logs whose headers declare no units, one in ms and g, one in s and kg: per-run units in
  // the manifest read both right (the same Q as the generator's).
  test::ScratchDir dir("loadcell_run_units");
  SyntheticLoadcellOptions so;
  so.seed = test::Seed() + 7;
  so.q_kg_s = 20e-3;
  const LoadcellLog truth = GenerateSyntheticLog(so, nullptr);
  LogFormat f;
  f.time_unit = "ms";
  std::string a = FormatLoadcellCsv(truth, f, {});
  a.replace(0, a.find('\n'), "t,reading");
  f = LogFormat{};
  f.mass_unit = "kg";
  std::string b = FormatLoadcellCsv(truth, f, {});
  b.replace(0, b.find('\n'), "t,reading");
  WriteFile(dir / "a.csv", a);
  WriteFile(dir / "b.csv", b);
  WriteFile(dir / "m.toml",
            "[defaults]\noutlet_mm = 18\nbaffle_mm = 2\nmass_unit = \"g\"\n"
            "[[run]]\nfile = \"a.csv\"\ntime_unit = \"ms\"\nrepeat = 1\n"
            "[[run]]\nfile = \"b.csv\"\ntime_unit = \"s\"\nmass_unit = \"kg\"\nrepeat = 2\n");
  WriteFile(dir / "m.csv", "file,outlet_mm,baffle_mm,repeat,time_unit,mass_unit\na.csv,18,2,1,ms,g\nb.csv,18,2,2,s,kg\n");
  for (const char* name : {"m.toml", "m.csv"}) {
    SCOPED_TRACE(name);
    const Manifest m = ReadManifest(dir / name, ReadOptions{});
    ASSERT_EQ(m.runs.size(), 2u);
    EXPECT_EQ(m.runs[0].time_unit, "ms");
    EXPECT_EQ(m.runs[1].mass_unit, "kg");
    const std::vector<RunOutcome> runs = ProcessRuns(m, FlowRateOptions{}, nullptr);
    for (const RunOutcome& r : runs) {
      ASSERT_TRUE(r.ok) << r.error;
      EXPECT_NEAR(r.result.q_kg_s, so.q_kg_s, 4 * r.result.q_se_kg_s);
    }
  }
  // Every header is checked before any log is analysed: a run unit that contradicts its header
  // (b.csv declares none, so give it a header that does) and a missing file, both listed.
  std::string b_ms = b;
  b_ms.replace(0, b_ms.find('\n'), "time_ms,mass_kg");
  WriteFile(dir / "b_ms.csv", b_ms);
  WriteFile(dir / "pre.toml",
            "[defaults]\noutlet_mm = 18\nbaffle_mm = 2\n"
            "[[run]]\nfile = \"a.csv\"\ntime_unit = \"ms\"\nmass_unit = \"g\"\n"
            "[[run]]\nfile = \"b_ms.csv\"\ntime_unit = \"s\"\n"
            "[[run]]\nfile = \"gone.csv\"\ntime_unit = \"s\"\nmass_unit = \"g\"\n");
  const Manifest pre = ReadManifest(dir / "pre.toml", ReadOptions{});
  try {
    CheckRunHeaders(pre);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()),
                AllOf(HasSubstr("2 of 3 log(s)"), HasSubstr("b_ms.csv:1: --time-unit s contradicts the unit \"ms\""),
                      HasSubstr("gone.csv: cannot open"), HasSubstr("pre.toml:9"), HasSubstr("pre.toml:12")));
  }
  WriteFile(dir / "bad.toml", "[[run]]\nfile = \"a.csv\"\noutlet_mm = 18\nbaffle_mm = 2\ntime_unit = \"hours\"\n");
  try {
    ReadManifest(dir / "bad.toml", ReadOptions{});
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("bad.toml:5"), HasSubstr("\"hours\"")));
  }
}

TEST(IncompleteFiles, ALastLineCutMidWriteIsNotReadAndWarned) {
  // The logger stopped (or is still writing) in the middle of the last row: the log is read up
  // to the last complete line with a warning, whatever part of the row is there, and gives the
  // same flow rate as the log without that row.
  SyntheticLoadcellOptions so;
  so.seed = test::Seed() + 11;
  so.q_kg_s = 12e-3;
  const LoadcellLog truth = GenerateSyntheticLog(so, nullptr);
  const std::string full = FormatLoadcellCsv(truth, LogFormat{}, {"rig 1"});
  const std::size_t last_start = full.rfind('\n', full.size() - 2) + 1;
  const std::string complete = full.substr(0, last_start);
  const LoadcellLog reference = ParseLoadcellLog(complete, "log.csv", ReadOptions{});
  const FlowRateResult q_ref = EstimateFlowRate(reference, FlowRateOptions{});
  const std::string last = full.substr(last_start);  // e.g. "24.480,443\n"
  std::vector<std::string> warnings;
  LogSink previous = SetLogSink([&](LogLevel level, std::string_view m) {
    if (level == LogLevel::kWarning) warnings.emplace_back(m);
  });
  for (std::size_t cut = 1; cut + 1 < last.size(); ++cut) {
    SCOPED_TRACE("cut after " + last.substr(0, cut));
    warnings.clear();
    const LoadcellLog log = ParseLoadcellLog(complete + last.substr(0, cut), "log.csv", ReadOptions{});
    EXPECT_EQ(log.size(), reference.size());
    EXPECT_GT(log.incomplete_last_line, 0);
    bool warned = false;
    for (const std::string& w : warnings)
      warned = warned || (w.find("no line end") != std::string::npos &&
                          w.find(fmt::format("log.csv:{}", log.incomplete_last_line)) != std::string::npos);
    EXPECT_TRUE(warned);
    EXPECT_DOUBLE_EQ(EstimateFlowRate(log, FlowRateOptions{}).q_kg_s, q_ref.q_kg_s);
  }
  // A complete log (every row ends with a line end) gives no such warning.
  warnings.clear();
  EXPECT_EQ(ParseLoadcellLog(full, "log.csv", ReadOptions{}).incomplete_last_line, 0);
  for (const std::string& w : warnings) EXPECT_EQ(w.find("no line end"), std::string::npos) << w;
  SetLogSink(previous);
}

}  // namespace
}  // namespace hopper::loadcell
