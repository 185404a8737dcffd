// hopper synth loadcell: synthetic load-cell logs with a known flow rate (exp/loadcell/synthetic.hpp).
//
//   hopper synth loadcell --out log.csv --q-grains-s 477 [--seed 7] [--pauses 1] [--force]
//       one log (50 Hz, 1 g steps, tare, start transient, impact offset, drain, spikes, a knock,
//       a dropped-sample gap, optional pauses);
//   hopper synth loadcell --campaign DIR --outlet-mm 18 --wb-over-d 0.5,1,2,... --repeats 5
//       --q0-grains-s 477 --beta1 0.29 --beta2 1.3 [--repeat-scatter 0.008] [--seed 2026]
//       a width sweep following Q/Q0 = 1 + beta1 exp(-W_B / (beta2 d)), with DIR/manifest.toml
//       (for hopper rate) and DIR/truth.csv (the true Q of every file). Repeats use different
//       file formats (comma/semicolon/tab, '.'/',' decimals, g/kg/N, s/ms, BOM, CRLF, comments).
#include <fmt/format.h>
#include <gsl/gsl_randist.h>
#include <gsl/gsl_rng.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "core/units.hpp"
#include "exp/loadcell/synthetic.hpp"

namespace hopper::apps {
namespace {

struct SynthLoadcellOptions {
  std::string out;       // single log
  std::string campaign;  // folder of a campaign
  bool force = false;
  double q_g_s = 0.0, q_grains_s = 0.0;
  double grain_diameter_mm = 2.0, grain_density_kg_m3 = 7800.0;
  std::uint64_t seed = 1;
  int pauses = 0;
  double steady_s = 20.0;
  // Campaign.
  double outlet_mm = 18.0;
  std::vector<double> wb_over_d;
  int repeats = 5;
  double q0_grains_s = 477.0, beta1 = 0.29, beta2 = 1.3, repeat_scatter = 0.008;

  bool Validate(std::string* why) const {
    if (out.empty() == campaign.empty()) {
      *why = "give either --out FILE.csv (one log) or --campaign DIR";
      return false;
    }
    if (!out.empty() && (q_g_s > 0) == (q_grains_s > 0)) {
      *why = "give exactly one of --q-g-s and --q-grains-s (> 0)";
      return false;
    }
    if (!campaign.empty() && (wb_over_d.empty() || repeats < 1 || !(q0_grains_s > 0) || !(beta2 > 0))) {
      *why = "--campaign needs --wb-over-d LIST, --repeats >= 1, --q0-grains-s > 0 and --beta2 > 0";
      return false;
    }
    if (!(grain_diameter_mm > 0) || !(grain_density_kg_m3 > 0) || !(outlet_mm > 0)) {
      *why = "--grain-diameter-mm, --grain-density-kg-m3 and --outlet-mm must be > 0";
      return false;
    }
    if (!(repeat_scatter >= 0)) {
      *why = fmt::format("--repeat-scatter = {} violates >= 0", repeat_scatter);
      return false;
    }
    return true;
  }
};

// File format of repeat r (1-based): every campaign exercises the reader's variants.
loadcell::LogFormat FormatOfRepeat(int r) {
  loadcell::LogFormat f;
  switch ((r - 1) % 5) {
    case 0: break;  // time_s,mass_g
    case 1: f.delimiter = ';'; f.decimal = ','; f.time_unit = "ms"; f.mass_unit = "kg"; f.bracket_units = true; f.crlf = true; break;
    case 2: f.delimiter = '\t'; f.mass_unit = "N"; break;
    case 3: f.bom = true; f.trailing_blank_lines = 2; break;
    case 4: f.delimiter = ' '; f.time_unit = "ms"; f.bracket_units = false; break;
  }
  return f;
}

void Run(const SynthLoadcellOptions& o) {
  std::string why;
  if (!o.Validate(&why)) throw InputError("hopper synth loadcell: " + why);
  const double grain_kg = SphereMass_kg(MmToM(o.grain_diameter_mm), o.grain_density_kg_m3);
  const Provenance prov = CommandProvenance(o.seed);
  if (!o.out.empty()) {
    loadcell::SyntheticLoadcellOptions s;
    s.q_kg_s = o.q_g_s > 0 ? o.q_g_s * kGram_kg : o.q_grains_s * grain_kg;
    s.seed = o.seed;
    s.n_pauses = o.pauses;
    s.steady_s = o.steady_s;
    loadcell::SyntheticLoadcellTruth truth;
    const loadcell::LoadcellLog log = loadcell::GenerateSyntheticLog(s, &truth);
    std::vector<std::string> comments = {
        "synthetic load-cell log (hopper synth loadcell), NOT a measurement",
        fmt::format("true flow rate: {:.6g} g/s = {:.6g} grains/s (grain mass {:.6g} g)", s.q_kg_s * 1e3, s.q_kg_s / grain_kg, grain_kg * 1e3),
        fmt::format("gate opens at {:.3f} s, drain starts at {:.3f} s, seed {}", truth.gate_open_s, truth.drain_start_s, o.seed)};
    for (const auto& c : ToCsvComments(prov)) comments.push_back(c);
    WriteTextAtomic(o.out, loadcell::FormatLoadcellCsv(log, loadcell::LogFormat{}, comments), o.force);
    std::printf("%s: %zu samples, true Q = %.6g g/s\n", o.out.c_str(), log.size(), s.q_kg_s * 1e3);
    return;
  }

  // Campaign.
  const std::string dir = o.campaign;
  CheckOutputWritable(dir + "/manifest.toml", o.force);
  CheckOutputWritable(dir + "/truth.csv", o.force);
  std::unique_ptr<gsl_rng, void (*)(gsl_rng*)> rng(gsl_rng_alloc(gsl_rng_mt19937), gsl_rng_free);
  gsl_rng_set(rng.get(), static_cast<unsigned long>(o.seed));
  std::string manifest = fmt::format(
      "# Synthetic campaign written by: {}\n"
      "# Law: Q/Q0 = 1 + beta1 exp(-W_B/(beta2 d)), Q0 = {} grains/s, beta1 = {}, beta2 = {}, d = {} mm;\n"
      "# each repeat scattered by a relative {} (normal). True values per file: truth.csv.\n"
      "[defaults]\noutlet_mm = {}\ngrain_diameter_mm = {}\ngrain_density_kg_m3 = {}\n",
      prov.command, o.q0_grains_s, o.beta1, o.beta2, o.grain_diameter_mm, o.repeat_scatter, o.outlet_mm,
      o.grain_diameter_mm, o.grain_density_kg_m3);
  CsvTable truth_table;
  truth_table.comments = ToCsvComments(prov);
  truth_table.comments.push_back("true flow rate of every synthetic file; Q_law from the width law, Q_true with the repeat scatter");
  truth_table.columns = {"file", "D_mm", "W_B_mm", "repeat", "Q_law_grains_per_s", "Q_true_grains_per_s", "Q_true_g_per_s", "n_pauses", "seed"};
  int k = 0;
  for (double x : o.wb_over_d) {
    const double wb_mm = x * o.grain_diameter_mm;
    const double q_law = o.q0_grains_s * (1.0 + o.beta1 * std::exp(-x / o.beta2));
    for (int r = 1; r <= o.repeats; ++r, ++k) {
      loadcell::SyntheticLoadcellOptions s;
      const double q_true = q_law * (1.0 + o.repeat_scatter * gsl_ran_ugaussian(rng.get()));
      s.q_kg_s = q_true * grain_kg;
      s.seed = o.seed * 1000 + static_cast<std::uint64_t>(k);
      s.steady_s = o.steady_s;
      s.n_pauses = (k % 7 == 3) ? 1 : 0;  // a clog that breaks in about one run in seven
      s.tare_kg = 0.2 + 0.1 * gsl_rng_uniform(rng.get());
      loadcell::SyntheticLoadcellTruth truth;
      const loadcell::LoadcellLog log = loadcell::GenerateSyntheticLog(s, &truth);
      const std::string name = fmt::format("D{:g}_WB{:05.2f}mm_r{}.csv", o.outlet_mm, wb_mm, r);
      std::vector<std::string> comments = {"synthetic load-cell log (hopper synth loadcell), NOT a measurement",
                                           fmt::format("D = {} mm, W_B = {} mm, repeat {}, seed {}", o.outlet_mm, wb_mm, r, s.seed)};
      loadcell::LogFormat fmt_r = FormatOfRepeat(r);
      if (fmt_r.delimiter == ' ') comments.push_back("columns separated by blanks");
      WriteTextAtomic(dir + "/" + name, loadcell::FormatLoadcellCsv(log, fmt_r, comments), o.force);
      manifest += fmt::format("\n[[run]]\nfile = \"{}\"\nbaffle_mm = {}\nrepeat = {}\n", name, wb_mm, r);
      truth_table.rows.push_back({name, CsvNumber(o.outlet_mm), CsvNumber(wb_mm), std::to_string(r), CsvNumber(q_law),
                                  CsvNumber(q_true), CsvNumber(q_true * grain_kg * 1e3), std::to_string(s.n_pauses),
                                  std::to_string(s.seed)});
    }
  }
  WriteTextAtomic(dir + "/manifest.toml", manifest, o.force);
  WriteCsvAtomic(dir + "/truth.csv", truth_table, o.force);
  std::printf("%s: %d logs, manifest.toml, truth.csv\n", dir.c_str(), k);
}

}  // namespace

void RegisterSynthLoadcell(CLI::App& synth, AppContext& context) {
  auto o = std::make_shared<SynthLoadcellOptions>();
  CLI::App* cmd = synth.add_subcommand("loadcell", "synthetic load-cell logs with a known flow rate (one log or a width-sweep campaign)");
  cmd->add_option("--out", o->out, "write one log to this CSV file");
  cmd->add_option("--campaign", o->campaign, "write a campaign (logs, manifest.toml, truth.csv) into this folder");
  cmd->add_flag("--force", o->force, "overwrite existing files");
  cmd->add_option("--q-g-s", o->q_g_s, "true flow rate [g/s] (one log)");
  cmd->add_option("--q-grains-s", o->q_grains_s, "true flow rate [grains/s] (one log)");
  cmd->add_option("--grain-diameter-mm", o->grain_diameter_mm, "grain diameter d [mm]")->capture_default_str();
  cmd->add_option("--grain-density-kg-m3", o->grain_density_kg_m3, "grain density [kg/m^3]")->capture_default_str();
  cmd->add_option("--seed", o->seed, "random seed")->capture_default_str();
  cmd->add_option("--pauses", o->pauses, "number of pauses (clogs that break) in one log")->capture_default_str();
  cmd->add_option("--steady-s", o->steady_s, "duration of the steady discharge [s]")->capture_default_str();
  cmd->add_option("--outlet-mm", o->outlet_mm, "campaign: outlet width D [mm]")->capture_default_str();
  cmd->add_option("--wb-over-d", o->wb_over_d, "campaign: baffle lengths W_B/d")->delimiter(',');
  cmd->add_option("--repeats", o->repeats, "campaign: repeats per configuration")->capture_default_str();
  cmd->add_option("--q0-grains-s", o->q0_grains_s, "campaign: Q0 of the width law [grains/s]")->capture_default_str();
  cmd->add_option("--beta1", o->beta1, "campaign: beta1 of the width law")->capture_default_str();
  cmd->add_option("--beta2", o->beta2, "campaign: beta2 of the width law")->capture_default_str();
  cmd->add_option("--repeat-scatter", o->repeat_scatter, "campaign: relative run-to-run scatter of Q (normal sd)")->capture_default_str();
  cmd->callback([o] { Run(*o); });
  (void)context;
}

}  // namespace hopper::apps
