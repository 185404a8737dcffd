// hopper calibrate FILE.toml --out DIR [--resume] [--force]: finds the scene parameters (plate
// friction, wall friction, ...) whose simulated width sweep matches a lab campaign, with
// uncertainties, in a budget of DEM runs (docs/calibration.md; the loop is fit/calibration.hpp).
// The lab target is the campaign table of `hopper rate --manifest` and/or the width law of
// `hopper fit width --out` ([target] width_fit; fit/calibration_target.hpp).
//
// The DEM runs go through `hopper sweep` (this same executable): every batch of designs becomes a
// sweep file with explicit [[case]] tables under DIR/sweeps/batch_NNN/, run with the shared run
// cache DIR/cache (a design run before costs nothing), and its DIR/.../cases.csv is read back.
//
// Outputs: DIR/calibration.json (parameters as `hopper fit` lists them, correlation,
// identifiability, dem_runs, every run, the surrogate, the posterior, the history, the
// confirmation sweep), DIR/calibration.h5 (the runs and the posterior samples), DIR/state.json
// (rewritten after every batch; --resume continues from it), a summary on stdout.
// Exit status: 0 done, 2 bad calibration file or options (nothing run), 3 no surrogate could be
// built or the sweep command failed.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "commands.hpp"
#include "core/config.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/hash.hpp"
#include "core/log.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "fit/calibration.hpp"
#include "fit/calibration_target.hpp"
#include "core/csv_read.hpp"

namespace hopper::apps {
namespace {

namespace fs = std::filesystem;

struct CalibrateCommandOptions {
  std::string file, out;
  bool resume = false, force = false;
};

struct RunSettings {
  std::string base_scene;  // absolute
  int jobs = 2, threads = 1;
  double duration_s = 0.0;  // 0: the scene's
  std::vector<std::pair<std::string, double>> truth;  // [truth] name = value
  std::string campaign;   // absolute path of the lab campaign ("" without one)
  std::string width_fit;  // absolute path of the width-law fit ("" without one)
};

std::string Resolve(const std::string& base_file, const std::string& path) {
  const fs::path p(path);
  return fs::absolute(p.is_absolute() ? p : fs::path(base_file).parent_path() / p).lexically_normal().string();
}

// The lab campaign table of `hopper rate --manifest` (one D only). sigma "measured": the rows'
// Q_se_grains_per_s; "pooled": se_i = s Q_i / sqrt(n_i) with the pooled relative repeat scatter
// s² = Σ (n_i − 1)(sd_i/Q_i)² / Σ (n_i − 1) (as `hopper fit --sigma-model pooled`), for campaigns
// of few repeats, whose own se are poor estimates.
fit::LabTarget ReadCampaign(const std::string& path, const std::string& sigma) {
  const CsvInput t = ReadCsvInput(path);
  const int d_col = t.Column("D_mm"), wb_col = t.Column("W_B_mm"), q_col = t.Column("Q_grains_per_s"),
            se_col = t.Column("Q_se_grains_per_s");
  const int n_col = t.HasColumn("n_used") ? t.Column("n_used") : -1;
  fit::LabTarget lab;
  lab.source = path;
  double d_mm = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> var, n_used;
  double pooled_sum = 0.0, pooled_dof = 0.0;
  const bool pooled = sigma == "pooled";
  const int sd_col = pooled ? t.Column("Q_sd_grains_per_s") : -1;
  if (pooled && n_col < 0) t.Column("n_used");  // InputError naming the missing column
  for (int r = 0; r < static_cast<int>(t.rows.size()); ++r) {
    if (n_col >= 0 && !t.IsEmpty(r, n_col) && t.Number(r, n_col) < 1) {
      LogWarning("{}:{}: W_B = {} mm has no valid repeat (n_used = 0); left out", path, t.lines[r], t.rows[r][wb_col]);
      continue;
    }
    const double d = t.Number(r, d_col);
    if (std::isnan(d_mm)) d_mm = d;
    if (std::abs(d - d_mm) > 1e-9)
      throw InputError(fmt::format("{}:{}: column \"D_mm\": {} differs from {} of the first row; a calibration target "
                                   "holds one outlet width",
                                   path, t.lines[r], d, d_mm));
    const double q = t.Number(r, q_col), se = pooled ? 1.0 : t.Number(r, se_col);
    if (pooled) {
      const double n = t.Number(r, n_col);
      n_used.push_back(n);
      if (n >= 2) {
        const double rel = t.Number(r, sd_col) / q;
        pooled_sum += (n - 1) * rel * rel;
        pooled_dof += n - 1;
      }
    }
    if (!(q > 0) || !(se > 0))
      throw InputError(fmt::format("{}:{}: Q_grains_per_s = {} and Q_se_grains_per_s = {} must be > 0 (a single repeat "
                                   "has no standard error)",
                                   path, t.lines[r], q, se));
    lab.wb_mm.push_back(t.Number(r, wb_col));
    lab.q_grains_per_s.push_back(q);
    var.push_back(se * se);
  }
  if (lab.wb_mm.empty()) throw InputError(fmt::format("{}: no configuration with a flow rate", path));
  if (pooled) {
    if (!(pooled_dof > 0) || !(pooled_sum > 0))
      throw InputError(fmt::format("{}: [target] sigma = \"pooled\" needs configurations with n_used >= 2 and a "
                                   "repeat scatter",
                                   path));
    const double rel = std::sqrt(pooled_sum / pooled_dof);
    for (size_t i = 0; i < var.size(); ++i) var[i] = std::pow(rel * lab.q_grains_per_s[i], 2) / n_used[i];
    lab.source += fmt::format(" (sigma pooled: relative repeat scatter {:.4g} over {} degrees of freedom)", rel,
                              pooled_dof);
  }
  lab.q_cov = Eigen::VectorXd::Map(var.data(), var.size()).asDiagonal();
  return lab;
}

// The grain diameter d of a width-law fit: [target] d_mm, else the fit's own (its data.d_source:
// "--d-mm X", or "column NAME" of its data table when every row has the same d).
double WidthFitGrainMm(const ConfigTable& target, const nlohmann::json& j, const std::string& path) {
  if (target.Has("d_mm")) {
    const double d = target.Double("d_mm");
    target.Check("d_mm", d > 0, "d_mm > 0 (the grain diameter of the width law)");
    return d;
  }
  const nlohmann::json data = j.is_object() && j.contains("data") ? j.at("data") : nlohmann::json::object();
  const std::string source = data.value("d_source", std::string());
  const std::string data_path = data.value("path", std::string());
  auto need = [&](const std::string& why) {
    target.Check("width_fit", false,
                 fmt::format("a fit that states its grain diameter, or [target] d_mm = d of the fit ({}: {})", path, why));
  };
  if (source.rfind("--d-mm ", 0) == 0) {
    char* end = nullptr;
    const double d = std::strtod(source.c_str() + 7, &end);
    if (d > 0 && std::isfinite(d)) return d;
    need(fmt::format("data.d_source = \"{}\"", source));
  }
  if (source.rfind("column ", 0) != 0) need(fmt::format("data.d_source = \"{}\"", source));
  // The table as the fit named it (relative to where it ran), else beside the fit's JSON.
  std::string table = data_path;
  if (!fs::exists(table) && !data_path.empty()) table = (fs::path(path).parent_path() / fs::path(data_path).filename()).string();
  if (data_path.empty() || !fs::exists(table)) need(fmt::format("its data table {} is not there to read d from", data_path));
  const CsvInput t = ReadCsvInput(table);
  const int col = t.Column(source.substr(7));
  double d = std::numeric_limits<double>::quiet_NaN();
  for (int r = 0; r < static_cast<int>(t.rows.size()); ++r) {
    if (t.IsEmpty(r, col)) continue;
    const double v = t.Number(r, col);
    if (std::isnan(d)) d = v;
    if (std::abs(v - d) > 1e-9 * std::abs(d)) need(fmt::format("{} has more than one d in column {}", data_path, source.substr(7)));
  }
  if (!(d > 0)) need(fmt::format("{} has no d > 0 in column {}", data_path, source.substr(7)));
  return d;
}

// The `hopper fit width --out` result named by [target] width_fit; errors carry the key's file:line.
fit::WidthFitLaw ReadWidthFitFile(const ConfigTable& target, const std::string& path) {
  if (!fs::exists(path)) target.Check("width_fit", false, fmt::format("the file exists (looked for {})", path));
  std::ifstream in(path);
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded()) target.Check("width_fit", false, fmt::format("a JSON file of hopper fit width --out ({} is not JSON)", path));
  const double d_mm = WidthFitGrainMm(target, j, path);
  try {
    return fit::ReadWidthFit(j, path, d_mm);
  } catch (const InputError& e) {
    throw InputError(fmt::format("{}: {}: {}", target.Where("width_fit"), target.Name("width_fit"), e.what()));
  }
}

// Reads the calibration file; every error names file:line and key.
fit::CalibrationOptions ReadCalibrationFile(const ConfigFile& file, RunSettings* run) {
  fit::CalibrationOptions o;
  const ConfigTable root = file.Root();
  const ConfigTable target = root.Table("target");
  const bool has_campaign = target.Has("campaign"), has_fit = target.Has("width_fit");
  if (!has_campaign && !has_fit)
    target.Check("campaign", false,
                 "[target] campaign = \"campaign.csv\" (of hopper rate --manifest) and/or width_fit = \"fit.json\" (of "
                 "hopper fit width --out)");
  fit::WidthFitLaw law;
  if (has_fit) {
    run->width_fit = Resolve(file.path(), target.String("width_fit"));
    law = ReadWidthFitFile(target, run->width_fit);
  } else if (target.Has("d_mm")) {
    target.Check("d_mm", false, "no d_mm without a width_fit (it is the grain diameter of the width law)");
  }
  fit::LabTarget campaign;
  if (has_campaign) {
    run->campaign = Resolve(file.path(), target.String("campaign"));
    if (!fs::exists(run->campaign))
      target.Check("campaign", false, fmt::format("the file exists (looked for {})", run->campaign));
    const std::string sigma = target.Choice("sigma", "measured", {"measured", "pooled"});
    campaign = ReadCampaign(run->campaign, sigma);
  } else if (target.Has("sigma")) {
    target.Check("sigma", false, "no sigma without a campaign (it chooses the campaign's standard errors)");
  }
  const ConfigTable scene = root.Table("scene");
  if (!scene.Has("base")) scene.Check("base", false, "[scene] base = \"path/to/scene.toml\" is required");
  run->base_scene = Resolve(file.path(), scene.String("base"));
  if (!fs::exists(run->base_scene))
    scene.Check("base", false, fmt::format("the file exists (looked for {})", run->base_scene));
  std::set<std::string> names;
  for (const ConfigTable& p : root.TableArray("parameter")) {
    fit::CalibrationParameter cp;
    cp.key = p.String("key");
    p.Check("key", cp.key.find('.') != std::string::npos, "a dotted scene key such as \"contact.plate_friction\"");
    p.Check("key", cp.key != "geometry.baffle_length_mm" && cp.key != "geometry.baffle_length_d",
            "the baffle length is the width of the sweep, not a parameter");
    cp.name = p.String("name", cp.key.substr(cp.key.rfind('.') + 1));
    p.Check("name", names.insert(cp.name).second, "names distinct among the parameters");
    cp.min = p.Double("min");
    cp.max = p.Double("max");
    p.Check("max", cp.max > cp.min, "max > min");
    o.parameters.push_back(cp);
  }
  if (o.parameters.empty()) root.Check("parameter", false, "at least one [[parameter]] table");
  const ConfigTable budget = root.Table("budget");
  o.budget_runs = static_cast<int>(budget.Int("dem_runs", 50));
  budget.Check("dem_runs", o.budget_runs >= 1 && o.budget_runs <= 100000, "1 <= dem_runs <= 100000");
  o.budget_wall_s = budget.Double("wall_s", 0.0);
  budget.Check("wall_s", o.budget_wall_s >= 0, "wall_s >= 0 (0: no limit)");
  const ConfigTable design = root.Table("design");
  o.widths_mm = design.DoubleArray("widths_mm", {});
  for (double w : o.widths_mm) design.Check("widths_mm", w >= 0, "every width >= 0 mm");
  if (has_fit) {
    // The simulated widths: given, else the campaign's, else those the width law was fitted to.
    if (o.widths_mm.empty()) o.widths_mm = has_campaign ? campaign.wb_mm : law.data_widths_mm;
    if (o.widths_mm.empty())
      design.Check("widths_mm", false,
                   fmt::format("[design] widths_mm: {} lists no fitted widths (residuals) to simulate", run->width_fit));
    try {
      o.lab = fit::WidthFitTarget(law, o.widths_mm);
    } catch (const InputError& e) {
      throw InputError(fmt::format("{}: {}", design.Where("widths_mm"), e.what()));
    }
    o.confirmation_lab = campaign;  // empty without a campaign: the confirmation is against the law
  } else {
    o.lab = campaign;
  }
  auto seeds = [&](const std::string& key, std::vector<std::uint64_t> fallback) {
    if (!design.Has(key)) return fallback;
    std::vector<std::uint64_t> s;
    for (double v : design.DoubleArray(key)) {
      design.Check(key, v >= 0 && v == std::floor(v) && v < 4e9, "a list of integers >= 0");
      s.push_back(static_cast<std::uint64_t>(v));
    }
    design.Check(key, !s.empty(), "a non-empty list");
    return s;
  };
  o.seeds = seeds("seeds", {1});
  o.confirmation_seeds = seeds("confirmation_seeds", {1001});
  o.initial_points = static_cast<int>(design.Int("initial_points", 0));
  design.Check("initial_points", o.initial_points >= 0, "initial_points >= 0 (0: automatic)");
  o.points_per_iteration = static_cast<int>(design.Int("points_per_iteration", 2));
  design.Check("points_per_iteration", o.points_per_iteration >= 1, "points_per_iteration >= 1");
  const ConfigTable r = root.Table("run");
  run->jobs = static_cast<int>(r.Int("jobs", 2));
  r.Check("jobs", run->jobs >= 1 && run->jobs <= 1024, "1 <= jobs <= 1024");
  run->threads = static_cast<int>(r.Int("threads", 1));
  r.Check("threads", run->threads >= 1 && run->threads <= 1024, "1 <= threads <= 1024");
  run->duration_s = r.Double("duration_s", 0.0);
  r.Check("duration_s", run->duration_s >= 0, "duration_s > 0 (or absent: the scene's)");
  o.seed = static_cast<std::uint64_t>(r.Int("seed", 1));
  o.mcmc_samples = static_cast<int>(r.Int("mcmc_samples", 4000));
  r.Check("mcmc_samples", o.mcmc_samples >= 100, "mcmc_samples >= 100");
  if (root.HasTable("truth")) {
    const ConfigTable truth = root.Table("truth");
    for (const auto& p : o.parameters)
      if (truth.Has(p.name)) run->truth.push_back({p.name, truth.Double(p.name)});
  }
  file.RejectUnknownKeys();
  std::string why;
  if (!o.Validate(&why)) throw InputError(fmt::format("{}: {}", file.path(), why));
  return o;
}

// The DEM simulator: batches of designs as `hopper sweep` runs with a shared cache.
class SweepSimulator : public fit::Simulator {
 public:
  SweepSimulator(const fit::CalibrationOptions& o, RunSettings run, std::string dir, bool quiet)
      : options_(o), run_(std::move(run)), dir_(std::move(dir)), quiet_(quiet) {}

  std::vector<fit::SimPoint> Run(const std::vector<fit::Design>& batch) override {
    std::vector<fit::SimPoint> out(batch.size());
    std::set<std::uint64_t> seeds;
    for (const fit::Design& d : batch) seeds.insert(d.seed);
    for (std::uint64_t seed : seeds) RunSeed(batch, seed, &out);
    return out;
  }

 private:
  std::set<std::string> CacheEntries() const {
    std::set<std::string> s;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir_ + "/cache", ec)) s.insert(e.path().filename().string());
    return s;
  }

  void RunSeed(const std::vector<fit::Design>& batch, std::uint64_t seed, std::vector<fit::SimPoint>* out) {
    std::string sub;
    for (int i = 1;; ++i) {
      sub = fmt::format("{}/sweeps/batch_{:03d}", dir_, i);
      if (!fs::exists(sub)) break;
    }
    fs::create_directories(sub);
    std::string text = fmt::format("# written by hopper calibrate: one case per design of this batch\n[sweep]\n"
                                   "name = \"{}\"\nscene = \"{}\"\nseeds = [{}]\n",
                                   fs::path(sub).filename().string(), run_.base_scene, seed);
    if (run_.duration_s > 0) text += fmt::format("duration_s = {:.17g}\n", run_.duration_s);
    std::vector<size_t> index;
    for (size_t i = 0; i < batch.size(); ++i) {
      if (batch[i].seed != seed) continue;
      index.push_back(i);
      text += "\n[[case]]\n";
      for (size_t j = 0; j < options_.parameters.size(); ++j)
        text += fmt::format("\"{}\" = {:.17g}\n", options_.parameters[j].key, batch[i].theta[j]);
      text += fmt::format("\"geometry.baffle_length_mm\" = {:.17g}\n", batch[i].wb_mm);
    }
    WriteTextAtomic(sub + "/sweep.toml", text, true);
    const std::set<std::string> before = CacheEntries();
    std::vector<std::string> args = {fs::read_symlink("/proc/self/exe").string(), "--quiet", "sweep", sub + "/sweep.toml", "--out", sub + "/out",
                                     "--cache", dir_ + "/cache", "--jobs", std::to_string(run_.jobs), "--threads",
                                     std::to_string(run_.threads)};
    const int status = RunChild(args, sub + "/sweep.log");
    if (status != 0 && status != 3)
      throw NumericalError(fmt::format("hopper sweep {} exited with status {} (log: {}/sweep.log)", sub + "/sweep.toml",
                                       status, sub));
    ReadCases(sub + "/out/cases.csv", batch, index, before, out);
  }

  static int RunChild(const std::vector<std::string>& args, const std::string& log) {
    const pid_t pid = fork();
    if (pid < 0) throw NumericalError("hopper calibrate: fork failed");
    if (pid == 0) {
      std::vector<char*> argv;
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      if (std::FILE* f = std::freopen(log.c_str(), "w", stdout)) (void)f;
      if (std::FILE* f = std::freopen(log.c_str(), "a", stderr)) (void)f;
      execv(argv[0], argv.data());
      _exit(127);
    }
    int wstatus = 0;
    while (waitpid(pid, &wstatus, 0) < 0) {
    }
    return WIFEXITED(wstatus) ? WEXITSTATUS(wstatus) : 128 + WTERMSIG(wstatus);
  }

  void ReadCases(const std::string& path, const std::vector<fit::Design>& batch, const std::vector<size_t>& index,
                 const std::set<std::string>& before, std::vector<fit::SimPoint>* out) const {
    const CsvInput t = ReadCsvInput(path);
    std::vector<int> key_cols;
    for (const auto& p : options_.parameters) key_cols.push_back(t.Column(p.key));
    const int wb_col = t.Column("W_B_mm"), hash_col = t.Column("case_hash"), status_col = t.Column("status"),
              q_col = t.Column("Q_grains_per_s"), se_col = t.Column("Q_se_grains_per_s"), wall_col = t.Column("wall_s"),
              msg_col = t.Column("message");
    auto num = [&](int r, int c) { return t.IsEmpty(r, c) ? std::numeric_limits<double>::quiet_NaN() : t.Number(r, c); };
    std::vector<bool> filled(batch.size(), false);
    for (int r = 0; r < static_cast<int>(t.rows.size()); ++r) {
      // The design of this row: nearest in (θ, W_B) among this batch's (values printed to 10 digits).
      size_t best = index.front();
      double best_d = 1e300;
      for (size_t i : index) {
        double d = std::abs(num(r, wb_col) - batch[i].wb_mm) / (1.0 + std::abs(batch[i].wb_mm));
        for (size_t j = 0; j < key_cols.size(); ++j)
          d += std::abs(num(r, key_cols[j]) - batch[i].theta[j]) / (1.0 + std::abs(batch[i].theta[j]));
        if (d < best_d) best_d = d, best = i;
      }
      if (best_d > 1e-6 || filled[best]) continue;
      fit::SimPoint& p = (*out)[best];
      p.status = t.rows[r][status_col];
      p.q_grains_per_s = num(r, q_col);
      p.q_se_grains_per_s = num(r, se_col);
      p.message = t.rows[r][msg_col];
      p.wall_s = num(r, wall_col);
      p.cached = before.count(t.rows[r][hash_col]) > 0;
      if (p.status == "steady" && !(p.q_grains_per_s > 0)) {
        p.status = "no_flow";
        p.message = "steady status with Q = 0: the flow stopped";
      }
      filled[best] = true;
    }
    for (size_t i : index)
      if (!filled[i]) {
        (*out)[i].status = "missing";
        (*out)[i].message = fmt::format("no row for this case in {}", path);
      }
  }

  const fit::CalibrationOptions& options_;
  RunSettings run_;
  std::string dir_;
  bool quiet_;
};

void WriteH5(const std::string& path, const fit::CalibrationResult& r, const fit::CalibrationOptions& o,
             const Provenance& provenance, bool force) {
  AtomicOutput out(path, force);
  H5File f = H5File::Create(out.temp_path());
  WriteProvenance(f.id(), provenance);
  H5EnsureGroup(f.id(), "/runs");
  const hsize_t n = r.runs.size(), p = o.parameters.size();
  std::vector<double> theta, wb, q, qse, wall;
  std::vector<std::int64_t> seed, iteration, used;
  std::vector<std::string> status, role;
  for (const fit::CalibrationRun& run : r.runs) {
    theta.insert(theta.end(), run.design.theta.begin(), run.design.theta.end());
    wb.push_back(run.design.wb_mm);
    q.push_back(run.result.q_grains_per_s);
    qse.push_back(run.result.q_se_grains_per_s);
    wall.push_back(run.result.wall_s);
    seed.push_back(static_cast<std::int64_t>(run.design.seed));
    iteration.push_back(run.iteration);
    used.push_back(run.Used() ? 1 : 0);
    status.push_back(run.result.status);
    role.push_back(run.role);
  }
  std::vector<std::string> names;
  for (const auto& x : o.parameters) names.push_back(x.name);
  if (n > 0) {
    H5WriteDoubles(f.id(), "/runs/theta", theta, {n, p}, "1");
    H5WriteDoubles(f.id(), "/runs/W_B_mm", wb, {n}, "mm");
    H5WriteDoubles(f.id(), "/runs/Q_grains_per_s", q, {n}, "1/s");
    H5WriteDoubles(f.id(), "/runs/Q_se_grains_per_s", qse, {n}, "1/s");
    H5WriteDoubles(f.id(), "/runs/wall_s", wall, {n}, "s");
    H5WriteInts(f.id(), "/runs/seed", seed, {n});
    H5WriteInts(f.id(), "/runs/iteration", iteration, {n});
    H5WriteInts(f.id(), "/runs/used", used, {n});
    H5WriteStrings(f.id(), "/runs/status", status);
    H5WriteStrings(f.id(), "/runs/role", role);
  }
  H5WriteStrings(f.id(), "/parameter_names", names);
  H5EnsureGroup(f.id(), "/posterior");
  const Eigen::MatrixXd& s = r.posterior.samples_theta;
  std::vector<double> flat;
  for (int i = 0; i < s.rows(); ++i)
    for (int j = 0; j < s.cols(); ++j) flat.push_back(s(i, j));
  if (!flat.empty()) H5WriteDoubles(f.id(), "/posterior/samples", flat, {static_cast<hsize_t>(s.rows()), p}, "1");
  H5EnsureGroup(f.id(), "/surrogate");
  const Eigen::MatrixXd& x = r.surrogate.inputs();
  std::vector<double> xf;
  for (int i = 0; i < x.rows(); ++i)
    for (int j = 0; j < x.cols(); ++j) xf.push_back(x(i, j));
  if (!xf.empty()) {
    H5WriteDoubles(f.id(), "/surrogate/inputs_scaled", xf, {static_cast<hsize_t>(x.rows()), static_cast<hsize_t>(x.cols())}, "1");
    const Eigen::VectorXd& a = r.surrogate.weights();
    H5WriteDoubles(f.id(), "/surrogate/weights", std::vector<double>(a.data(), a.data() + a.size()), {static_cast<hsize_t>(a.size())}, "1");
    const Eigen::VectorXd& b = r.surrogate.trend();
    H5WriteDoubles(f.id(), "/surrogate/trend", std::vector<double>(b.data(), b.data() + b.size()), {static_cast<hsize_t>(b.size())}, "1");
    H5SetAttribute(f.id(), "/surrogate", "length_scales", r.surrogate.hyper().length);
    H5SetAttribute(f.id(), "/surrogate", "signal_sd", r.surrogate.hyper().signal_sd);
    H5SetAttribute(f.id(), "/surrogate", "extra_noise_sd", r.surrogate.hyper().extra_noise_sd);
  }
  f.Close();
  out.Commit();
}

std::string Num(double v, int digits = 4) { return std::isfinite(v) ? fmt::format("{:.{}g}", v, digits) : "-"; }

std::string Summary(const fit::CalibrationResult& r, const fit::CalibrationOptions& o, const RunSettings& run,
                    double wall_s, nlohmann::json* truth_json) {
  std::string s = fmt::format("calibration: {} DEM runs ({} executed now, {} from the cache), stop: {}; wall {:.0f} s\n",
                              r.runs.size(), r.runs_executed, r.runs_cached, r.stop_reason, wall_s);
  s += fmt::format("{:<8} {:>10} {:>10} {:>10} {:>22}  {}\n", "name", "value", "sigma", "laplace", "95 % interval", "note");
  for (size_t j = 0; j < r.parameters.size(); ++j) {
    const fit::FitParameter& p = r.parameters[j];
    s += fmt::format("{:<8} {:>10} {:>10} {:>10} {:>22}  {}\n", p.name, Num(p.value), Num(p.sigma, 2),
                     Num(r.sigma_laplace[j], 2), fmt::format("[{}, {}]", Num(p.ci95_low), Num(p.ci95_high)),
                     p.identifiable ? "" : "NOT IDENTIFIABLE: " + p.note);
  }
  if (r.parameters.size() == 2) s += fmt::format("correlation {:.3f}\n", r.correlation(0, 1));
  if (!r.identifiability_note.empty()) s += r.identifiability_note + "\n";
  const auto& c = r.confirmation;
  s += fmt::format("confirmation at θ*: chi2 = {} for {} dof, p = {}\n", Num(c.chi2), c.dof, Num(c.p_value, 3));
  s += fmt::format("  {:>8} {:>18} {:>18}\n", "W_B_mm", "Q_lab", "Q_sim(θ*)");
  for (size_t k = 0; k < c.wb_mm.size(); ++k)
    s += fmt::format("  {:>8} {:>18} {:>18}  {}\n", Num(c.wb_mm[k]), Num(c.q_lab[k]) + " ± " + Num(c.q_lab_se[k], 2),
                     Num(c.q[k]) + " ± " + Num(c.q_se[k], 2), c.status[k] == "steady" ? "" : c.status[k]);
  *truth_json = nlohmann::json::array();
  for (const auto& [name, value] : run.truth) {
    for (const fit::FitParameter& p : r.parameters) {
      if (p.name != name) continue;
      const double z = (p.value - value) / p.sigma;
      const bool within = std::abs(z) <= 2.0, covered = p.ci95_low <= value && value <= p.ci95_high;
      s += fmt::format("truth {} = {}: {} ({:+.2f} σ), 95 % interval {}\n", name, Num(value),
                       within ? "recovered within 2σ" : "NOT recovered within 2σ", z,
                       covered ? "covers it" : "does NOT cover it");
      truth_json->push_back({{"name", name}, {"value", value}, {"z", std::isfinite(z) ? nlohmann::json(z) : nlohmann::json(nullptr)},
                             {"within_2_sigma", within}, {"covered_by_ci95", covered}});
    }
  }
  (void)o;
  return s;
}

void RunCalibrate(const CalibrateCommandOptions& c, AppContext& context) {
  const ConfigFile file = ConfigFile::Load(c.file);
  RunSettings run;
  const fit::CalibrationOptions o = ReadCalibrationFile(file, &run);
  const std::string dir = c.out;
  const std::string json_path = dir + "/calibration.json", h5_path = dir + "/calibration.h5",
                    state_path = dir + "/state.json";
  std::string inputs = file.text() + "\n" + Sha256FileHex(run.base_scene) + "\n";
  if (!run.campaign.empty()) inputs += Sha256FileHex(run.campaign);
  if (!run.width_fit.empty()) inputs += "\nwidth_fit " + Sha256FileHex(run.width_fit);
  const std::string fingerprint = Sha256Hex(inputs);
  fit::CalibrationState state;
  if (c.resume && fs::exists(state_path)) {
    std::ifstream in(state_path);
    nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
    if (j.is_discarded()) throw InputError(fmt::format("{}: not valid JSON (remove it or run with --force)", state_path));
    state = fit::StateFromJson(j);
    if (state.fingerprint != fingerprint)
      throw InputError(fmt::format("{}: belongs to another calibration file, base scene or lab target than {}; "
                                   "start over with --force",
                                   state_path, c.file));
    LogInfo("resuming from {} ({} runs done)", state_path, state.runs.size());
  } else {
    if (!c.force && (fs::exists(json_path) || fs::exists(state_path)))
      throw InputError(fmt::format("{}: holds a calibration; continue it with --resume or start over with --force", dir));
    if (c.force) {
      std::error_code ec;
      fs::remove(state_path, ec);
      fs::remove_all(dir + "/sweeps", ec);  // the run cache DIR/cache is kept: its runs stay free
    }
  }
  state.fingerprint = fingerprint;
  fs::create_directories(dir);
  SweepSimulator sim(o, run, fs::absolute(dir).string(), context.quiet);
  const auto start = std::chrono::steady_clock::now();
  auto save = [&](const fit::CalibrationState& s) { WriteJsonAtomic(state_path, fit::ToJson(s), true); };
  const fit::CalibrationResult r = fit::Calibrate(o, sim, &state, save);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  const Provenance provenance = CommandProvenance(file.path(), file.text(), o.seed);
  nlohmann::json truth;
  const std::string summary = Summary(r, o, run, wall_s, &truth);
  nlohmann::json j = fit::ToJson(r, o);
  j["truth"] = truth;
  j["wall_s"] = wall_s;
  j["scene"] = {{"base", run.base_scene}, {"duration_s", run.duration_s > 0 ? nlohmann::json(run.duration_s) : nlohmann::json(nullptr)},
                {"jobs", run.jobs}, {"threads", run.threads}};
  j["provenance"] = ToJson(provenance);
  WriteH5(h5_path, r, o, provenance, true);
  WriteJsonAtomic(json_path, j, true);
  std::fputs(summary.c_str(), stdout);
  std::fputs(fmt::format("results: {}\n", json_path).c_str(), stdout);
}

}  // namespace

void RegisterCalibrate(CLI::App& app, AppContext& context) {
  auto o = std::make_shared<CalibrateCommandOptions>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate",
      "find scene parameters (plate and wall friction, ...) that match a lab campaign, with uncertainties, "
      "in a budget of DEM runs (docs/calibration.md)");
  cmd->add_option("file", o->file, "calibration file (TOML): [target] (campaign and/or width_fit), [scene], [[parameter]], [budget], [design], [run], [truth]")
      ->required();
  cmd->add_option("--out", o->out, "output directory: calibration.json, calibration.h5, state.json, sweeps/, cache/")->required();
  cmd->add_flag("--resume", o->resume, "continue the calibration in --out from its state.json (finished runs are not repeated)");
  cmd->add_flag("--force", o->force, "start over in an --out that holds a calibration (its run cache is kept)");
  cmd->callback([o, &context] { RunCalibrate(*o, context); });
}

}  // namespace hopper::apps
