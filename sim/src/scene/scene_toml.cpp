// The effective scene as canonical TOML text (scene.hpp SceneToToml): the inverse of the parser
// in scene.cpp, key for key. Every number is written in the file's unit (mm for lengths, as in
// docs/scene.md) as the shortest text that the parser's own conversion (MmToM, or a multiple of d
// for baffle_length_d) turns back into exactly the double of the Scene, so that
// ParseScene(SceneToToml(s)) == s bit for bit. tests/sim/scene_toml_test.cpp checks that round
// trip and that every key the parser asks for is written. The one derived length, W_B from width_mm,
// is found by asking the parser (BaffleLine).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include "core/units.hpp"
#include "sim/scene/scene.hpp"

namespace hopper::sim {
namespace {

// Shortest text of a double that reads back to it, always a TOML float ("18.0", "1e-06").
std::string FloatText(double v) {
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

// x and the 8 doubles on either side of it, nearest first.
std::vector<double> NearbyDoubles(double x) {
  std::vector<double> out = {x};
  double below = x, above = x;
  for (int k = 1; k <= 8; ++k) {
    below = std::nextafter(below, -INFINITY);
    above = std::nextafter(above, INFINITY);
    out.push_back(below);
    out.push_back(above);
  }
  return out;
}

// The text of a number x in a file unit such that reader(x) == target exactly: the shortest among
// the doubles near `estimate` (the nearest to it at equal length). A value that no such x gives
// (a grain of an HDF5 grains file, in m) is written as the estimate: it reads back within an ulp.
// `exact` (if given) says which.
std::string ExactText(double target, double estimate, const std::function<double(double)>& reader, bool* exact = nullptr) {
  std::string best;
  for (const double x : NearbyDoubles(estimate)) {
    if (reader(x) != target) continue;
    const std::string text = FloatText(x);
    if (best.empty() || text.size() < best.size()) best = text;
  }
  if (exact) *exact = !best.empty();
  return best.empty() ? FloatText(estimate) : best;
}

std::string MmText(double m, bool* exact = nullptr) {
  return ExactText(m, MToMm(m), [](double mm) { return MmToM(mm); }, exact);
}

// A TOML basic string.
std::string StringText(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      out += fmt::format("\\u{:04X}", static_cast<unsigned>(static_cast<unsigned char>(c)));
    } else {
      out += c;
    }
  }
  return out + "\"";
}

// Lines of one table: key = value.
class TableText {
 public:
  explicit TableText(std::string* out) : out_(out) {}
  TableText& Float(const char* key, double v) { return Line(key, FloatText(v)); }
  TableText& Mm(const char* key, double m) { return Line(key, MmText(m)); }
  TableText& Int(const char* key, std::int64_t v) { return Line(key, std::to_string(v)); }
  TableText& Bool(const char* key, bool v) { return Line(key, v ? "true" : "false"); }
  TableText& String(const char* key, const std::string& v) { return Line(key, StringText(v)); }
  TableText& Line(const char* key, const std::string& value) {
    *out_ += fmt::format("{} = {}\n", key, value);
    return *this;
  }

 private:
  std::string* out_;
};

TableText Table(std::string* out, const char* header) {
  *out += fmt::format("{}[{}]\n", out->empty() ? "" : "\n", header);
  return TableText(out);
}

// [geometry] of a hopper: D, the baffle line (W_B in one of its spellings), the heights.
void WriteGeometry(const Scene& s, const std::string& baffle_line, std::string* out) {
  const HopperGeometry& g = s.geometry;
  TableText t = Table(out, "geometry");
  t.Mm("outlet_mm", g.outlet_m);
  *out += baffle_line + "\n";
  t.Mm("height_mm", g.height_m).Mm("baffle_height_mm", g.baffle_height_m).Mm("fill_height_mm", g.fill_height_m);
}

void WriteHopperTables(const Scene& s, const std::string& baffle_line, std::string* out) {
  WriteGeometry(s, baffle_line, out);
  const FillParams& f = s.fill;
  Table(out, "fill")
      .String("method", ToString(f.method))
      .Float("pour_speed_m_s", f.pour_speed_m_s)
      .Float("pour_band_d", f.pour_band_d)
      .Float("pour_fraction", f.pour_fraction)
      .Float("lattice_gap", f.lattice_gap)
      .Float("jitter", f.jitter)
      .Float("packing_fraction", f.packing_fraction)
      .Float("settle_max_s", f.settle_max_s)
      .Float("settle_speed_m_s", f.settle_speed_m_s)
      .Int("grains", f.grains);
  const ReinjectParams& r = s.reinject;
  Table(out, "reinject")
      .String("mode", ToString(r.mode))
      .Mm("below_mm", r.below_m)
      .Float("speed_m_s", r.speed_m_s)
      .Float("interval_s", r.interval_s);
  if (const FieldsParams& p = s.fields; p.enabled)
    Table(out, "fields")
        .Float("interval_s", p.interval_s)
        .Float("start_s", p.start_s)
        .Mm("cell_mm", p.cell_m)
        .String("kernel", cg::ToString(p.kernel))
        .Mm("width_mm", p.width_m)
        .Int("block_snapshots", p.block_snapshots)
        .Bool("contacts", p.contacts)
        .Mm("outlet_band_mm", p.outlet_band_m)
        .Mm("outlet_cell_mm", p.outlet_cell_m)
        .Mm("outlet_width_mm", p.outlet_width_m)
        .Mm("transition_cell_mm", p.transition_cell_m)
        .Float("transition_fraction", p.transition_fraction);
  Table(out, "order")
      .Float("interval_s", s.order.interval_s)
      .Float("neighbour_factor", s.order.neighbour_factor)
      .Float("ordered_above", s.order.ordered_above);
  Table(out, "clogging").Float("no_flow_s", s.clog.no_flow_s).Bool("stop_on_clog", s.clog.stop_on_clog);
}

void WriteExplicitTables(const Scene& s, std::string* out) {
  for (const ExplicitGrain& g : s.explicit_grains)
    Table(out, "[grain]")
        .Mm("x_mm", g.x_m)
        .Mm("y_mm", g.y_m)
        .Float("vx_m_s", g.vx_m_s)
        .Float("vy_m_s", g.vy_m_s)
        .Float("omega_rad_s", g.omega_rad_s)
        .Mm("diameter_mm", g.diameter_m);
  for (const WallSegment& w : s.walls)
    Table(out, "[wall]")
        .Line("from_mm", fmt::format("[{}, {}]", MmText(w.x0_m), MmText(w.y0_m)))
        .Line("to_mm", fmt::format("[{}, {}]", MmText(w.x1_m), MmText(w.y1_m)));
}

std::string Text(const Scene& s, const std::string& baffle_line) {
  std::string out;
  Table(&out, "scene").String("name", s.name).String("kind", ToString(s.kind));
  const GrainMaterial& g = s.grains;
  Table(&out, "grains")
      .Mm("diameter_mm", g.diameter_m)
      .Float("size_spread", g.size_spread)
      .Float("density_kg_m3", g.density_kg_m3)
      .Float("youngs_modulus_Pa", g.youngs_modulus_Pa)
      .Float("poisson_ratio", g.poisson_ratio);
  const ContactParams& c = s.contact;
  Table(&out, "contact")
      .Float("friction", c.friction)
      .Float("wall_friction", c.wall_friction)
      .Float("restitution", c.restitution)
      .Float("plate_friction", c.plate_friction)
      .Float("plate_spring_period_steps", c.plate_spring_period_steps);
  // g* from the inclination where that is how the parser gets this g* (the plate's normal load
  // g cos θ needs θ too), else g* itself (θ is then derived from it as the parser does).
  if (InPlaneGravity_m_s2(s.inclination_deg) == s.gravity_m_s2) {
    Table(&out, "gravity").Float("inclination_deg", s.inclination_deg);
  } else {
    Table(&out, "gravity").Float("gravity_m_s2", s.gravity_m_s2);
  }
  const TimeParams& t = s.time;
  Table(&out, "time")
      .Line("step_s", t.step_auto ? StringText("auto") : FloatText(t.step_s))
      .Float("auto_steps_per_contact", t.auto_steps_per_contact)
      .Float("impact_speed_m_s", t.impact_speed_m_s)
      .Float("duration_s", t.duration_s)
      .Float("warmup_min_s", t.warmup_min_s)
      .Float("sample_interval_s", t.sample_interval_s)
      .Float("trajectory_interval_s", t.trajectory_interval_s);
  Table(&out, "run")
      .Int("seed", static_cast<std::int64_t>(s.seed))
      .Int("threads", s.threads)
      .Float("checkpoint_interval_s", s.checkpoint_interval_s);
  Table(&out, "neighbour").Float("skin_d", s.neighbour.skin_d);
  if (s.kind == SceneKind::kHopper) {
    WriteHopperTables(s, baffle_line, &out);
  } else {
    WriteExplicitTables(s, &out);
  }
  return out;
}

// The line of W_B: the shortest text of baffle_length_mm, baffle_length_d (W_B = r d) and width_mm
// (W_B = (W - D) / 2) that the parser reads back as exactly this W_B (baffle_length_mm on a tie).
// The first two are one multiplication, repeated here; the multiply-add of width_mm may be
// contracted differently in the parser than here, so the parser itself is asked which width text
// gives this W_B (only when one would be shorter).
std::string BaffleLine(const Scene& s) {
  const HopperGeometry& g = s.geometry;
  const double d = s.grains.diameter_m;
  bool exact_mm = false, exact_d = false;
  const std::string mm = MmText(g.baffle_length_m, &exact_mm);
  const std::string r = ExactText(g.baffle_length_m, g.baffle_length_m / d, [d](double x) { return x * d; }, &exact_d);
  std::string best;
  if (exact_mm) best = "baffle_length_mm = " + mm;
  if (exact_d && (best.empty() || r.size() < mm.size())) best = "baffle_length_d = " + r;
  const std::size_t best_value = best.empty() ? std::string::npos : best.size() - best.find('=') - 2;
  std::vector<std::string> widths;
  for (const double w : NearbyDoubles(MToMm(g.width_m)))
    if (const std::string text = FloatText(w); text.size() < best_value) widths.push_back(text);
  std::stable_sort(widths.begin(), widths.end(), [](const std::string& a, const std::string& b) { return a.size() < b.size(); });
  for (const std::string& w : widths) {
    try {
      if (ParseScene(Text(s, "width_mm = " + w), "width").geometry == g) return "width_mm = " + w;
    } catch (const std::exception&) {
      // not this one
    }
  }
  return best.empty() ? "baffle_length_mm = " + mm : best;  // failing all: within an ulp or two
}

}  // namespace

std::string SceneToToml(const Scene& s) { return Text(s, s.kind == SceneKind::kHopper ? BaffleLine(s) : ""); }

}  // namespace hopper::sim
