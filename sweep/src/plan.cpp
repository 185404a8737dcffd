// Sweep files: reading, expansion into cases, validation against the scene parser, and the
// content hash of a case (sweep/plan.hpp; keys and rules in docs/sweeps.md).
#include "sweep/plan.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "core/config.hpp"
#include "core/error.hpp"
#include "core/hash.hpp"
#include "sim/scene/filling.hpp"
#include "sim/scene/run.hpp"

namespace hopper::sweep {
namespace {

namespace fs = std::filesystem;
constexpr char kSceneName[] = "effective scene";

// A value as TOML text (strings quoted and escaped by toml++'s own formatter).
std::string DoubleText(double v);

std::string TomlValueText(const toml::node& node) {
  if (const auto d = node.value_exact<double>()) return DoubleText(*d);  // shortest text that reads back the same
  if (const auto i = node.value_exact<std::int64_t>()) return std::to_string(*i);
  toml::table wrap;
  node.visit([&](auto&& n) { wrap.insert_or_assign("v", n); });
  std::ostringstream ss;
  ss << toml::toml_formatter{wrap};
  std::string s = ss.str();
  const auto eq = s.find("= ");
  s = eq == std::string::npos ? s : s.substr(eq + 2);
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

std::string DoubleText(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // stays a TOML float
  return s;
}

// Keys of a raw TOML table in file order (toml++ iterates them sorted by name).
std::vector<std::pair<std::string, const toml::node*>> InFileOrder(const toml::table& t) {
  std::vector<std::pair<std::string, const toml::node*>> out;
  for (const auto& [k, node] : t) out.emplace_back(std::string(k.str()), &node);
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.second->source().begin.line < b.second->source().begin.line;
  });
  return out;
}

bool IsRangeTable(const toml::node& node) {
  const toml::table* t = node.as_table();
  return t && (t->contains("start") || t->contains("stop") || t->contains("num"));
}

struct KeyNode {
  std::string dotted;
  const toml::node* node;
  ConfigTable parent;
  std::string key;  // in parent
};

// Dotted scene keys of a [vary] or [[case]] table: quoted ("geometry.outlet_mm" = ...) or
// written as TOML dotted keys / sub-tables (geometry.outlet_mm = ...). Marks every key as known.
void Flatten(const ConfigTable& ct, const toml::table& raw, const std::string& prefix, bool ranges, std::vector<KeyNode>* out) {
  for (const auto& [k, node] : InFileOrder(raw)) {
    ct.Has(k);
    const std::string dotted = prefix.empty() ? k : prefix + "." + k;
    if (node->is_table() && !(ranges && IsRangeTable(*node))) {
      Flatten(ct.Table(k), *node->as_table(), dotted, ranges, out);
    } else {
      out->push_back({dotted, node, ct, k});
    }
  }
}

std::string Quoted(const std::string& key) { return "\"" + key + "\""; }

// The list of values of one [vary] key.
std::vector<Assignment> VaryValues(const KeyNode& kn, const std::string& path) {
  std::vector<Assignment> values;
  const std::string label = fmt::format("vary.{}", Quoted(kn.dotted));
  if (IsRangeTable(*kn.node)) {
    const ConfigTable r = kn.parent.Table(kn.key);
    const double start = r.Double("start"), stop = r.Double("stop");
    const std::int64_t num = r.Int("num");
    r.Check("num", num >= 1 && num <= 100000, "1 <= num <= 100000 (values from start to stop, both included)");
    for (std::int64_t i = 0; i < num; ++i) {
      const double v = num == 1 ? start : start + (stop - start) * static_cast<double>(i) / static_cast<double>(num - 1);
      values.push_back({kn.dotted, DoubleText(v), r.Where("start")});
    }
    return values;
  }
  const toml::array* arr = kn.node->as_array();
  if (!arr || arr->empty())
    throw InputError(fmt::format("{}: {} = {} has the wrong type: expected a non-empty list of values or a range "
                                 "{{ start = .., stop = .., num = .. }}",
                                 kn.parent.Where(kn.key), label, kn.parent.ValueText(kn.key)));
  for (const toml::node& v : *arr) {
    const std::size_t line = v.source().begin.line;
    values.push_back({kn.dotted, TomlValueText(v), fmt::format("{}:{}", path, line ? line : kn.node->source().begin.line)});
  }
  return values;
}

// Keys that say the same thing in two ways: assigning one removes the other from the base scene.
const std::vector<std::vector<std::string>>& Alternatives() {
  static const std::vector<std::vector<std::string>> groups = {
      {"geometry.baffle_length_d", "geometry.baffle_length_mm"},
      {"gravity.inclination_deg", "gravity.gravity_m_s2"},
  };
  return groups;
}

std::vector<std::string> Split(const std::string& key) {
  std::vector<std::string> parts;
  std::string part;
  std::istringstream ss(key);
  while (std::getline(ss, part, '.')) parts.push_back(part);
  return parts;
}

// The scene's message without its "effective scene:LINE: " prefix (that line is in a generated text).
std::string SceneMessage(const std::string& what) {
  static const std::regex prefix(std::string("^") + kSceneName + R"((:[0-9]+)*: )");
  return std::regex_replace(what, prefix, "", std::regex_constants::format_first_only);
}

// Parses the effective scene (and checks the time step as hopper sim does, with
// --allow-unsafe-dt when the sweep allows it); InputError as is.
sim::Scene ParseEffective(const std::string& text, bool allow_unsafe_dt) {
  sim::Scene scene = sim::ParseScene(text, kSceneName);
  sim::CheckTimeStep(scene, allow_unsafe_dt);
  return scene;
}

std::string AssignmentList(const std::vector<Assignment>& a, std::uint64_t seed) {
  std::string s;
  for (const Assignment& x : a) s += fmt::format("{}{} = {}", s.empty() ? "" : ", ", x.key, x.value_text);
  return s + fmt::format("{}seed = {}", s.empty() ? "" : ", ", seed);
}

// Configurations: the [vary] lists combined (cross or zip), then crossed with the [[case]] tables.
std::vector<std::vector<Assignment>> Configurations(const std::string& combine, const std::vector<std::vector<Assignment>>& lists,
                                                    const std::vector<std::vector<Assignment>>& explicit_cases) {
  std::vector<std::vector<Assignment>> combos = {{}};
  if (combine == "zip" && !lists.empty()) {
    for (const auto& list : lists)
      if (list.size() != lists.front().size())
        throw InputError(fmt::format("{}: vary.{} has {} values but vary.{} has {}: combine = \"zip\" takes lists of one length",
                                     list.front().where, Quoted(list.front().key), list.size(), Quoted(lists.front().front().key),
                                     lists.front().size()));
    combos.assign(lists.front().size(), {});
    for (const auto& list : lists)
      for (std::size_t i = 0; i < list.size(); ++i) combos[i].push_back(list[i]);
  } else {
    for (const auto& list : lists) {
      std::vector<std::vector<Assignment>> next;
      for (const auto& c : combos)
        for (const Assignment& a : list) {
          next.push_back(c);
          next.back().push_back(a);
        }
      combos = std::move(next);
    }
  }
  if (explicit_cases.empty()) return combos;
  std::vector<std::vector<Assignment>> configurations;
  for (const auto& ec : explicit_cases)
    for (const auto& c : combos) {
      std::vector<Assignment> both = ec;
      for (const Assignment& a : c) {
        for (const Assignment& e : ec)
          if (e.key == a.key)
            throw InputError(fmt::format("{}: case key {} is also in [vary] ({}): give each key in one place", e.where,
                                         Quoted(e.key), a.where));
        both.push_back(a);
      }
      configurations.push_back(both);
    }
  return configurations;
}

}  // namespace

std::string EffectiveSceneText(const std::string& base_text, const std::string& base_path,
                               const std::vector<Assignment>& assignments, std::uint64_t seed,
                               std::optional<double> duration_s) {
  toml::table root;
  try {
    root = toml::parse(base_text, base_path);
  } catch (const toml::parse_error& e) {
    throw InputError(fmt::format("{}:{}:{}: invalid TOML: {}", base_path, e.source().begin.line, e.source().begin.column,
                                 e.description()));
  }
  auto table_of = [&](const std::vector<std::string>& parts, const Assignment& a) {
    toml::table* t = &root;
    for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
      toml::node* n = t->get(parts[i]);
      if (!n) n = &t->insert_or_assign(parts[i], toml::table{}).first->second;
      if (!n->is_table())
        throw InputError(fmt::format("{}: {} = {}: {} is not a table in the scene", a.where, a.key, a.value_text, parts[i]));
      t = n->as_table();
    }
    return t;
  };
  for (const Assignment& a : assignments) {
    const std::vector<std::string> parts = Split(a.key);
    if (parts.size() < 2 || std::any_of(parts.begin(), parts.end(), [](const std::string& p) { return p.empty(); }))
      throw InputError(fmt::format("{}: {} = {}: expected a dotted scene key table.key (e.g. geometry.outlet_mm)", a.where,
                                   Quoted(a.key), a.value_text));
    for (const auto& group : Alternatives())
      if (std::find(group.begin(), group.end(), a.key) != group.end())
        for (const std::string& other : group)
          if (other != a.key) {
            const std::vector<std::string> op = Split(other);
            if (toml::table* t = root[op[0]].as_table()) t->erase(op[1]);
          }
    toml::table* t = table_of(parts, a);
    toml::table value = toml::parse("v = " + a.value_text);
    value.get("v")->visit([&](auto&& n) { t->insert_or_assign(parts.back(), n); });
  }
  toml::table* run = table_of({"run", "seed"}, {"run.seed", std::to_string(seed), base_path});
  run->insert_or_assign("seed", static_cast<std::int64_t>(seed));
  if (duration_s) table_of({"time", "duration_s"}, {"time.duration_s", DoubleText(*duration_s), base_path})
                      ->insert_or_assign("duration_s", *duration_s);
  // A grains file relative to the base scene stays the same file when the scene moves.
  if (toml::table* meta = root["scene"].as_table())
    if (const auto file = meta->get_as<std::string>("grains_file"); file && fs::path(file->get()).is_relative())
      meta->insert_or_assign("grains_file", fs::absolute(fs::path(base_path).parent_path() / file->get()).string());
  std::ostringstream ss;
  ss << "# Effective scene of a hopper sweep case: " << base_path << " with " << AssignmentList(assignments, seed) << "\n";
  ss << toml::toml_formatter{root} << "\n";
  return ss.str();
}

sim::Scene CaseKeyScene(const sim::Scene& scene) {
  sim::Scene key = scene;
  key.name.clear();
  key.threads = 0;
  key.checkpoint_interval_s = 0;
  key.time.step_auto = false;  // the resolved step, however it was asked for
  return key;
}

std::string CaseHash(const sim::Scene& scene) {
  return Sha256Hex(sim::SceneToToml(CaseKeyScene(scene)) + fmt::format("engine = {}\n", kEngineVersion));
}

CaseCost EstimateCost(const sim::Scene& scene) {
  CaseCost c;
  const bool hopper = scene.kind == sim::SceneKind::kHopper;
  c.grains = hopper ? sim::HopperGrainCount(scene) : static_cast<std::int64_t>(scene.explicit_grains.size());
  const double time_s = scene.time.duration_s + (hopper ? scene.fill.settle_max_s : 0.0);
  c.steps = static_cast<std::int64_t>(std::ceil(time_s / scene.time.step_s));
  c.particle_steps = static_cast<double>(c.grains) * static_cast<double>(c.steps);
  return c;
}

SweepPlan LoadSweep(const std::string& path) {
  const ConfigFile file = ConfigFile::Load(path);
  return ParseSweep(file.text(), path);
}

SweepPlan ParseSweep(const std::string& text, const std::string& path) {
  const ConfigFile file = ConfigFile::FromString(text, path);
  const toml::table raw = toml::parse(text, path);
  SweepPlan plan;
  plan.path = path;
  plan.text = text;
  const ConfigTable root = file.Root();
  const ConfigTable meta = root.Table("sweep");
  plan.name = meta.String("name", fs::path(path).stem().string());
  meta.Check("name", !plan.name.empty() && plan.name.find('/') == std::string::npos, "a non-empty name without '/'");
  const std::string scene_rel = meta.String("scene");
  plan.scene_path = fs::path(scene_rel).is_absolute() ? scene_rel : (fs::path(path).parent_path() / scene_rel).lexically_normal().string();
  if (plan.scene_path.empty()) plan.scene_path = scene_rel;
  plan.combine = meta.Choice("combine", "cross", {"cross", "zip"});
  if (meta.Has("seeds") && meta.Has("repeats")) meta.Check("repeats", false, "give seeds or repeats, not both");
  if (meta.Has("duration_s")) {
    plan.duration_s = meta.Double("duration_s");
    meta.Check("duration_s", *plan.duration_s > 0 && *plan.duration_s <= 1e4, "0 < duration_s <= 10000");
  }
  plan.allow_unsafe_dt = meta.Bool("allow_unsafe_dt", false);
  if (meta.Has("repeats")) {
    const std::int64_t n = meta.Int("repeats");
    meta.Check("repeats", n >= 1 && n <= 100000, "1 <= repeats <= 100000 (seeds 1 .. repeats)");
    for (std::int64_t s = 1; s <= n; ++s) plan.seeds.push_back(static_cast<std::uint64_t>(s));
  } else if (meta.Has("seeds")) {
    const toml::array* arr = raw["sweep"]["seeds"].as_array();
    bool ok = arr && !arr->empty();
    std::set<std::int64_t> seen;
    for (std::size_t i = 0; ok && i < arr->size(); ++i) {
      const auto v = arr->get(i)->value_exact<std::int64_t>();
      ok = v && *v >= 0 && seen.insert(*v).second;
      if (ok) plan.seeds.push_back(static_cast<std::uint64_t>(*v));
    }
    meta.Check("seeds", ok, "a non-empty list of distinct integers >= 0");
  }

  // Base scene: must itself be valid (its own file:line messages).
  const ConfigFile base = ConfigFile::Load(plan.scene_path);
  const sim::Scene base_scene = sim::LoadScene(plan.scene_path);
  if (plan.seeds.empty()) plan.seeds.push_back(base_scene.seed);

  // [vary] lists and [[case]] tables.
  std::vector<std::vector<Assignment>> lists;
  if (const toml::table* vary = raw["vary"].as_table()) {
    std::vector<KeyNode> keys;
    Flatten(root.Table("vary"), *vary, "", true, &keys);
    for (const KeyNode& kn : keys) lists.push_back(VaryValues(kn, path));
  }
  std::vector<std::vector<Assignment>> explicit_cases;
  if (const toml::array* arr = raw["case"].as_array()) {
    const std::vector<ConfigTable> tables = root.TableArray("case");
    for (std::size_t i = 0; i < tables.size() && i < arr->size(); ++i) {
      std::vector<KeyNode> keys;
      Flatten(tables[i], *arr->get(i)->as_table(), "", false, &keys);
      std::vector<Assignment> one;
      for (const KeyNode& kn : keys)
        one.push_back({kn.dotted, TomlValueText(*kn.node), kn.parent.Where(kn.key)});
      if (one.empty()) tables[i].Check("", false, "a [[case]] with at least one \"table.key\" = value");
      explicit_cases.push_back(one);
    }
  }
  file.RejectUnknownKeys();

  // Every single value against the scene rules first: the message names its own line.
  auto check_one = [&](const Assignment& a, const std::string& label) {
    if (a.key == "run.seed" || a.key == "scene.name")
      throw InputError(fmt::format("{}: {} = {}: {} is set by the sweep, not varied (use [sweep] seeds or repeats)", a.where,
                                   label, a.value_text, a.key));
    const std::string effective = EffectiveSceneText(base.text(), plan.scene_path, {a}, plan.seeds.front(), plan.duration_s);
    try {
      ParseEffective(effective, plan.allow_unsafe_dt);
    } catch (const InputError& e) {
      throw InputError(fmt::format("{}: {} = {}: {}", a.where, label, a.value_text, SceneMessage(e.what())));
    }
  };
  for (const auto& list : lists)
    for (const Assignment& a : list) check_one(a, "vary." + Quoted(a.key));
  for (std::size_t i = 0; i < explicit_cases.size(); ++i)
    for (const Assignment& a : explicit_cases[i]) check_one(a, fmt::format("case[{}].{}", i + 1, Quoted(a.key)));

  plan.configurations = Configurations(plan.combine, lists, explicit_cases);
  for (const auto& c : plan.configurations)
    for (const Assignment& a : c)
      if (std::find(plan.keys.begin(), plan.keys.end(), a.key) == plan.keys.end()) plan.keys.push_back(a.key);

  // Cases: every configuration once per seed; the full combination is checked too.
  std::map<std::string, int> first_of_hash;
  for (std::size_t ci = 0; ci < plan.configurations.size(); ++ci)
    for (std::uint64_t seed : plan.seeds) {
      SweepCase c;
      c.index = static_cast<int>(plan.cases.size());
      c.configuration = static_cast<int>(ci);
      c.assignments = plan.configurations[ci];
      c.seed = seed;
      c.allow_unsafe_dt = plan.allow_unsafe_dt;
      c.scene_text = EffectiveSceneText(base.text(), plan.scene_path, c.assignments, seed, plan.duration_s);
      try {
        c.scene = ParseEffective(c.scene_text, plan.allow_unsafe_dt);
      } catch (const InputError& e) {
        const std::string where = c.assignments.empty() ? path : c.assignments.front().where;
        throw InputError(fmt::format("{}: case {} ({}): {}", where, c.index, AssignmentList(c.assignments, seed), SceneMessage(e.what())));
      }
      c.scene.path = "";
      c.hash = CaseHash(c.scene);
      const auto [it, fresh] = first_of_hash.emplace(c.hash, c.index);
      if (!fresh)
        throw InputError(fmt::format("{}: case {} ({}) is the same run as case {} ({}): the two give the same resolved scene",
                                     c.assignments.empty() ? path : c.assignments.front().where, c.index,
                                     AssignmentList(c.assignments, seed), it->second,
                                     AssignmentList(plan.cases[it->second].assignments, seed)));
      plan.cases.push_back(std::move(c));
    }
  return plan;
}

}  // namespace hopper::sweep
