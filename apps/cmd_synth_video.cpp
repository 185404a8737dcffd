// hopper synth video --out DIR: renders a synthetic clip of beads flowing down to an outlet
// (exp/video/synthetic.hpp: kinematic chain flow, analytic anti-aliased beads, back-lit or
// front-lit look, noise, blur, motion blur, uneven illumination, optional MJPG compression) with
// its exact truth, and a track.toml that tracks it.
//
// Outputs in DIR: clip.mkv (FFV1, lossless) | clip.avi (MJPG) | frames/ (PNG, 8 or 16 bit),
// truth.h5 (exp/video/track_io.hpp), track.toml. Speeds are given in m/s at the outlet centre
// and far from it, converted with --mm-per-px and --fps.
//
// With --trajectory FILE.h5 (an H5MD trajectory of `hopper sim`) the beads are the simulated
// grains instead, one video frame per trajectory frame (fps = 1 / trajectory interval), mapped
// to pixels with --mm-per-px and the origin --origin-x-m/--origin-y-m (exp/video/trajectory_source.hpp;
// by default the whole box, y up in metres -> y down in pixels). The truth file has the same
// layout; flow_rate_per_frame counts the true net crossings (down +1, back up -1, core/crossing_line.hpp) of the line --line-y-m.
// --exposure-s T adds motion blur: each frame integrates the grains over [t_k - T/2, t_k + T/2],
// positions between trajectory frames by cubic Hermite interpolation of the stored positions and
// velocities (rule and jump handling in exp/video/trajectory_source.hpp); the truth stays the
// position at mid-exposure t_k. In the kinematic mode --exposure-s is --exposure x --fps.
//
// hopper synth compare --truth DIR/truth.h5 --tracks tracks.h5: the detections of `hopper track`
// against that truth (exp/video/synthetic.hpp MatchToTruth), frame by frame: beads found, false
// detections, RMS localisation error, and the tracked outlet crossings next to the true ones.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <optional>
#include <random>
#include <string>

#include "commands.hpp"
#include "core/crossing_line.hpp"
#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/h5.hpp"
#include "core/output.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "exp/video/frame_source.hpp"
#include "exp/video/populations.hpp"
#include "exp/video/synthetic.hpp"
#include "exp/video/trajectory_source.hpp"
#include "exp/video/track_io.hpp"
#include "progress.hpp"

namespace hopper::apps {
namespace {

struct SynthVideoOptions {
  std::string out;
  std::string look = "backlit";
  std::string codec = "ffv1";
  int frames = 200;
  int width_px = 320, height_px = 200;
  double diameter_px = 12.0;
  double mm_per_px = 2.0 / 12.0;
  double fps = 1000.0;
  double v_outlet_m_s = 0.5, v_far_m_s = 0.05;
  double gap = 0.02;
  double noise = 2.0;
  double psf_sigma_px = 0.7;
  double exposure = 0.0;
  double exposure_s = 0.0;
  double illumination_gradient = 0.15;
  std::vector<double> dark_line_y_px;  // horizontal dark lines (water line, plate edge)
  double dark_line_width_px = 3.0, dark_edge_px = 0.0;
  int bit_depth = 8;
  std::uint64_t seed = 1;
  bool force = false;
  std::vector<std::string> populations;  // NAME:DIAMETER_PX:LOOK:FRACTION (a bidisperse flow)
  // --trajectory mode.
  std::string trajectory;
  double origin_x_m = 0.0, origin_y_m = 0.0, line_y_m = 0.0;
  bool frames_given = false, width_given = false, height_given = false, origin_x_given = false, origin_y_given = false,
       line_given = false, kinematic_given = false, exposure_given = false, exposure_s_given = false;
};

void RunSynthVideoTrajectory(const SynthVideoOptions& o, const AppContext& context);

// --dark-line-y-px / --dark-edge-px: dark bands that are not beads, as dark as a bead
// (transmission 0.15): horizontal lines of --dark-line-width-px and a strip along the left border.
void AddDarkLines(const SynthVideoOptions& o, video::RenderOptions* r) {
  for (const double y : o.dark_line_y_px) {
    video::DarkLine line;
    line.x0_px = 0.0;
    line.x1_px = 1.0;
    line.y0_px = line.y1_px = y;
    line.width_px = o.dark_line_width_px;
    r->dark_lines.push_back(line);
  }
  if (o.dark_edge_px > 0.0) {
    video::DarkLine edge;
    edge.x0_px = edge.x1_px = -0.5;
    edge.y0_px = 0.0;
    edge.y1_px = 1.0;
    edge.width_px = 2.0 * o.dark_edge_px;
    r->dark_lines.push_back(edge);
  }
}

// The three outputs of a synthetic clip in DIR: the clip (clip.mkv | clip.avi | frames/),
// truth.h5 and track.toml, checked before any work (no overwrite without --force). The clip is
// written under a temporary name that keeps its extension (FFmpeg chooses the container from
// it) and renamed by CommitClip(); without it the temporary clip is removed.
struct ClipOutputs {
  ClipOutputs(const std::string& out, const std::string& codec, bool force_overwrite) : force(force_overwrite) {
    namespace fs = std::filesystem;
    const fs::path dir(out);
    clip = codec == "png" ? (dir / "frames").string() : (dir / (codec == "ffv1" ? "clip.mkv" : "clip.avi")).string();
    truth_path = (dir / "truth.h5").string();
    toml_path = (dir / "track.toml").string();
    CheckOutputWritable(clip, force);
    CheckOutputWritable(truth_path, force);
    CheckOutputWritable(toml_path, force);
    fs::create_directories(dir);
    clip_temp = (dir / fmt::format(".{}.tmp-{}{}", fs::path(clip).filename().string(), ::getpid(),
                                   fs::path(clip).extension().string()))
                    .string();
  }
  ~ClipOutputs() {
    std::error_code ec;
    if (!committed) std::filesystem::remove_all(clip_temp, ec);
  }
  void CommitClip() const {
    if (force) std::filesystem::remove_all(clip);
    std::filesystem::rename(clip_temp, clip);
    committed = true;
  }
  std::string clip, truth_path, toml_path, clip_temp;
  bool force;
  mutable bool committed = false;
};

// The checks all three kinds of clip share (each kind calls them in its own order).
void CheckSynthCodec(const SynthVideoOptions& o) {
  if (o.codec != "ffv1" && o.codec != "mjpg" && o.codec != "png")
    throw InputError(fmt::format("--codec = \"{}\" is not one of ffv1, mjpg, png", o.codec));
}
void CheckSynthFramesAndScale(const SynthVideoOptions& o) {
  if (o.frames < 2 || o.frames > 100000) throw InputError(fmt::format("--frames = {} violates 2 <= frames <= 100000", o.frames));
  if (!(o.mm_per_px > 0 && o.fps > 0)) throw InputError(fmt::format("--mm-per-px = {} and --fps = {} must be > 0", o.mm_per_px, o.fps));
}
void CheckSynthBitDepth(const SynthVideoOptions& o) {
  if (o.bit_depth == 16 && o.codec != "png") throw InputError("--bit-depth 16 needs --codec png (FFV1/MJPG frames are 8 bit here)");
}

// The kinematic chain flow of the options (frame size, gap, speeds converted from m/s to px/frame
// with --mm-per-px and --fps) for beads of `diameter_px` (the largest with populations).
video::KinematicOptions SynthChainFlow(const SynthVideoOptions& o, double diameter_px) {
  video::KinematicOptions k;
  k.width_px = o.width_px;
  k.height_px = o.height_px;
  k.diameter_px = diameter_px;
  k.gap = o.gap;
  const double px_frame_per_m_s = 1e3 / o.mm_per_px / o.fps;
  k.v_outlet_px_frame = o.v_outlet_m_s * px_frame_per_m_s;
  k.v_far_px_frame = o.v_far_m_s * px_frame_per_m_s;
  return k;
}

// The renderer's options of the command line for `look`: bit depth, noise, blur, illumination and
// the dark bands (front-lit on a dark plate); no motion blur (each kind sets its own).
video::RenderOptions SynthRenderOptions(const SynthVideoOptions& o, video::Look look) {
  video::RenderOptions r;
  r.look = look;
  r.bit_depth = o.bit_depth;
  if (look == video::Look::kFrontLit) r.background_level = 40.0;
  r.read_noise = o.noise;
  r.psf_sigma_px = o.psf_sigma_px;
  r.illumination_gradient = o.illumination_gradient;
  AddDarkLines(o, &r);
  return r;
}

// The root attributes every truth.h5 has (hopper synth compare reads them): look, bead diameter,
// scale, frame rate, size, frames and the outlet band [x0, x1].
struct TruthClipAttributes {
  std::string look;
  double diameter_px, mm_per_px, fps;
  int width_px, height_px, frames;
  double outlet_x0_px, outlet_x1_px;
};
void WriteTruthClipAttributes(hid_t file, const TruthClipAttributes& a) {
  H5SetAttribute(file, "/", "look", a.look);
  H5SetAttribute(file, "/", "diameter_px", a.diameter_px);
  H5SetAttribute(file, "/", "mm_per_px", a.mm_per_px);
  H5SetAttribute(file, "/", "fps", a.fps);
  H5SetAttribute(file, "/", "width_px", static_cast<std::int64_t>(a.width_px));
  H5SetAttribute(file, "/", "height_px", static_cast<std::int64_t>(a.height_px));
  H5SetAttribute(file, "/", "frames", static_cast<std::int64_t>(a.frames));
  H5SetAttribute(file, "/", "outlet_x0_px", a.outlet_x0_px);
  H5SetAttribute(file, "/", "outlet_x1_px", a.outlet_x1_px);
}

// The track.toml that tracks a synthetic clip: its [video], [scale], [detect] (+ [[population]]
// tables), [link] (search radius), [outlet] (the counting line) and [fields] (cells of 2 d).
struct SynthTrackToml {
  std::string clip, source;  // clip file name; " from TRAJECTORY" or ""
  double fps, mm_per_px;
  std::string scale_keys;    // after mm_per_px, e.g. "bead_diameter_mm = 2\n"
  std::string look;
  std::string detect_keys;   // after look, e.g. "diameter_px = 12\n"
  std::string populations;   // [[population]] tables
  double search_radius_px, outlet_y_px, outlet_x0_px, outlet_x1_px, cell_mm;
};
std::string SynthTrackTomlText(const SynthTrackToml& t) {
  return fmt::format(
      "# Tracks {clip} (written by hopper synth video{source}; truth in truth.h5)\n"
      "[video]\nfps = {fps}\n\n"
      "[scale]\nmm_per_px = {mm}\n{scale}\n"
      "[detect]\nlook = \"{look}\"\n{detect}\n{pops}"
      "[link]\nsearch_radius_px = {sr}\nmemory_frames = 2\n\n"
      "[outlet]\ny_px = {oy}\nx0_px = {x0}\nx1_px = {x1}\n\n"
      "[fields]\ncell_mm = {cell}\nkernel = \"lucy\"\nwidth_mm = {cw}\nblock_frames = 20\n",
      fmt::arg("clip", t.clip), fmt::arg("source", t.source), fmt::arg("fps", t.fps), fmt::arg("mm", t.mm_per_px),
      fmt::arg("scale", t.scale_keys), fmt::arg("look", t.look), fmt::arg("detect", t.detect_keys), fmt::arg("pops", t.populations),
      fmt::arg("sr", t.search_radius_px), fmt::arg("oy", t.outlet_y_px), fmt::arg("x0", t.outlet_x0_px), fmt::arg("x1", t.outlet_x1_px),
      fmt::arg("cell", t.cell_mm), fmt::arg("cw", t.cell_mm));
}

// The keys every synthetic clip's track.toml has: the clip, frame rate, scale and look, the link
// radius, the outlet line [x0, x1] at y and cells of 2 d (d the bead diameter in px).
SynthTrackToml SynthTrackTomlOf(const ClipOutputs& outputs, double fps, double mm_per_px, const std::string& look, double search_radius_px,
                                double outlet_y_px, double x0, double x1, double diameter_px) {
  SynthTrackToml t;
  t.clip = std::filesystem::path(outputs.clip).filename().string();
  t.fps = fps;
  t.mm_per_px = mm_per_px;
  t.look = look;
  t.search_radius_px = search_radius_px;
  t.outlet_y_px = outlet_y_px;
  t.outlet_x0_px = x0;
  t.outlet_x1_px = x1;
  t.cell_mm = 2.0 * diameter_px * mm_per_px;
  return t;
}

void RunSynthVideoPopulations(const SynthVideoOptions& o, const AppContext& context);

void RunSynthVideo(const SynthVideoOptions& o, const AppContext& context) {
  if (!o.trajectory.empty()) return RunSynthVideoTrajectory(o, context);
  if (!o.populations.empty()) return RunSynthVideoPopulations(o, context);
  video::Look look;
  if (!video::ParseLook(o.look, &look)) throw InputError(fmt::format("--look = \"{}\" is not one of backlit, frontlit", o.look));
  CheckSynthCodec(o);
  CheckSynthFramesAndScale(o);
  CheckSynthBitDepth(o);

  const video::KinematicOptions k = SynthChainFlow(o, o.diameter_px);
  video::RenderOptions r = SynthRenderOptions(o, look);
  r.exposure_fraction = o.exposure;
  if (o.exposure_s_given) {
    if (o.exposure_given) throw InputError("give --exposure (fraction of the frame interval) or --exposure-s (seconds), not both");
    if (!(o.exposure_s >= 0.0 && o.exposure_s <= 1.0 / o.fps))
      throw InputError(fmt::format("--exposure-s = {} s violates 0 <= exposure_s <= 1 / fps = {} s", o.exposure_s, 1.0 / o.fps));
    r.exposure_fraction = o.exposure_s * o.fps;
  }
  std::string why;
  if (!r.Validate(&why)) throw InputError(why);
  const video::KinematicFlow flow(k, o.seed);  // InputError if invalid

  const ClipOutputs outputs(o.out, o.codec, o.force);

  const Provenance provenance = CommandProvenance(o.seed);

  AtomicOutput truth_out(outputs.truth_path, o.force);
  {
    H5File h5 = H5File::Create(truth_out.temp_path());
    WriteProvenance(h5.id(), provenance);
    video::TruthWriter truth(h5.id());
    video::FrameSink sink(outputs.clip_temp, o.codec, cv::Size(o.width_px, o.height_px), o.fps);
    std::mt19937_64 rng(o.seed + 1);
    Progress progress("synth video", o.frames, "frames", context.quiet);
    for (int f = 0; f < o.frames; ++f) {
      sink.Write(video::Render(flow, f, r, rng));
      truth.Write(flow.At(f));
      progress.Update(f + 1);
    }
    progress.Finish();
    sink.Close();
    const double x0 = flow.options().outlet_centre_px - 0.5 * flow.options().outlet_half_width_px;
    const double x1 = flow.options().outlet_centre_px + 0.5 * flow.options().outlet_half_width_px;
    WriteTruthClipAttributes(h5.id(), {video::ToString(look), o.diameter_px, o.mm_per_px, o.fps, o.width_px, o.height_px, o.frames, x0, x1});
    H5SetAttribute(h5.id(), "/", "flow_rate_per_frame", flow.FlowRatePerFrame(x0, x1));
    H5SetAttribute(h5.id(), "/", "flow_rate_grains_per_s", flow.FlowRatePerFrame(x0, x1) * o.fps);
    H5SetAttribute(h5.id(), "/", "v_outlet_m_s", o.v_outlet_m_s);
    H5SetAttribute(h5.id(), "/", "v_far_m_s", o.v_far_m_s);
    H5SetAttribute(h5.id(), "/", "codec", o.codec);
    SynthTrackToml toml = SynthTrackTomlOf(outputs, o.fps, o.mm_per_px, video::ToString(look), 0.5 * o.diameter_px, 0.75 * (o.height_px - 1),
                                           x0, x1, o.diameter_px);
    toml.scale_keys = fmt::format("bead_diameter_mm = {}\n", o.diameter_px * o.mm_per_px);
    toml.detect_keys = fmt::format("diameter_px = {}\n", o.diameter_px);
    WriteTextAtomic(outputs.toml_path, SynthTrackTomlText(toml), o.force);
  }
  outputs.CommitClip();
  truth_out.Commit();
  fmt::print("wrote {} ({} frames, {}x{} px, {}), {} and {}\n", outputs.clip, o.frames, o.width_px, o.height_px, video::ToString(look), outputs.truth_path,
             outputs.toml_path);
}

// --population NAME:DIAMETER_PX:LOOK:FRACTION, e.g. "large:12:opaque:0.6".
struct SynthPopulation {
  std::string name;
  double diameter_px = 0.0, fraction = 0.0;
  video::BeadLook look = video::BeadLook::kOpaque;
};
SynthPopulation ParseSynthPopulation(const std::string& text) {
  std::vector<std::string> part;
  std::size_t start = 0;
  for (std::size_t k = 0; k <= text.size(); ++k)
    if (k == text.size() || text[k] == ':') {
      part.push_back(text.substr(start, k - start));
      start = k + 1;
    }
  SynthPopulation p;
  auto bad = [&](const std::string& why) {
    return InputError(fmt::format("--population \"{}\": {}; expected NAME:DIAMETER_PX:LOOK:FRACTION, e.g. large:12:opaque:0.6", text, why));
  };
  if (part.size() != 4) throw bad(fmt::format("{} fields", part.size()));
  p.name = part[0];
  try {
    p.diameter_px = std::stod(part[1]);
    p.fraction = std::stod(part[3]);
  } catch (const std::exception&) {
    throw bad("DIAMETER_PX and FRACTION must be numbers");
  }
  if (!video::ParseBeadLook(part[2], &p.look)) throw bad(fmt::format("LOOK = \"{}\" is not one of opaque, glass", part[2]));
  video::Population check;
  check.name = p.name;
  check.diameter_px = p.diameter_px;
  std::string why;
  if (!check.Validate(&why)) throw bad(why);
  if (!(p.fraction > 0 && p.fraction <= 1)) throw bad(fmt::format("FRACTION = {} violates 0 < fraction <= 1", p.fraction));
  return p;
}

// A bidisperse (or polydisperse) back-lit clip: the chains of the kinematic flow with beads of
// several populations (exp/video/populations.hpp MixedFlow); glass beads in the lens look.
void RunSynthVideoPopulations(const SynthVideoOptions& o, const AppContext& context) {
  if (o.look != "backlit") throw InputError("--population needs --look backlit (the glass lens look is back-lit)");
  CheckSynthCodec(o);
  CheckSynthFramesAndScale(o);
  if (o.exposure_given || o.exposure_s_given) throw InputError("--population: motion blur (--exposure, --exposure-s) is not drawn for populations");
  CheckSynthBitDepth(o);
  std::vector<SynthPopulation> pops;
  video::MixedFlowOptions m;
  std::vector<std::uint8_t> glass;
  for (const std::string& text : o.populations) {
    pops.push_back(ParseSynthPopulation(text));
    for (std::size_t j = 0; j + 1 < pops.size(); ++j)
      if (pops[j].name == pops.back().name) throw InputError(fmt::format("--population: two populations are named \"{}\"", pops.back().name));
    m.diameters_px.push_back(pops.back().diameter_px);
    m.fractions.push_back(pops.back().fraction);
    glass.push_back(pops.back().look == video::BeadLook::kGlass);
  }
  m.kinematic = SynthChainFlow(o, *std::max_element(m.diameters_px.begin(), m.diameters_px.end()));
  const video::RenderOptions r = SynthRenderOptions(o, video::Look::kBackLit);
  std::string why;
  if (!r.Validate(&why)) throw InputError(why);
  const video::MixedFlow flow(m, o.seed);  // InputError if invalid
  const ClipOutputs outputs(o.out, o.codec, o.force);
  const Provenance provenance = CommandProvenance(o.seed);
  const cv::Size size(o.width_px, o.height_px);
  AtomicOutput truth_out(outputs.truth_path, o.force);
  {
    H5File h5 = H5File::Create(truth_out.temp_path());
    WriteProvenance(h5.id(), provenance);
    video::TruthWriter truth(h5.id());
    video::ColumnAppender population(h5.id(), "/truth/population", "", true);
    video::FrameSink sink(outputs.clip_temp, o.codec, size, o.fps);
    std::mt19937_64 rng(o.seed + 1);
    Progress progress("synth video", o.frames, "frames", context.quiet);
    for (int f = 0; f < o.frames; ++f) {
      const video::MixedTruth t = flow.At(f);
      sink.Write(video::RenderMixed(t, glass, size, r, rng));
      truth.Write(t.beads);
      population.Append(std::vector<std::int64_t>(t.population.begin(), t.population.end()));
      progress.Update(f + 1);
    }
    progress.Finish();
    sink.Close();
    const video::KinematicOptions& k = flow.options().kinematic;
    const double x0 = k.outlet_centre_px - 0.5 * k.outlet_half_width_px, x1 = k.outlet_centre_px + 0.5 * k.outlet_half_width_px;
    const std::vector<double> q = flow.FlowRatePerFrame(x0, x1);
    double q_all = 0.0;
    std::string names, toml_pops;
    for (std::size_t p = 0; p < pops.size(); ++p) {
      q_all += q[p];
      names += (p ? "," : "") + pops[p].name;
      toml_pops += fmt::format("[[population]]\nname = \"{}\"\ndiameter_px = {}\nlook = \"{}\"\n\n", pops[p].name, pops[p].diameter_px,
                               video::ToString(pops[p].look));
      const std::string group = "/populations/" + pops[p].name;
      H5EnsureGroup(h5.id(), group);
      H5SetAttribute(h5.id(), group, "index", static_cast<std::int64_t>(p));
      H5SetAttribute(h5.id(), group, "diameter_px", pops[p].diameter_px);
      H5SetAttribute(h5.id(), group, "look", std::string(video::ToString(pops[p].look)));
      H5SetAttribute(h5.id(), group, "fraction", pops[p].fraction);
      H5SetAttribute(h5.id(), group, "flow_rate_grains_per_s", q[p] * o.fps);
    }
    H5SetAttribute(h5.id(), "/truth/population", "names", names);
    // diameter_px: the largest (synth compare: margin, pairing distance).
    WriteTruthClipAttributes(h5.id(), {"backlit", k.diameter_px, o.mm_per_px, o.fps, o.width_px, o.height_px, o.frames, x0, x1});
    H5SetAttribute(h5.id(), "/", "flow_rate_per_frame", q_all);
    H5SetAttribute(h5.id(), "/", "flow_rate_grains_per_s", q_all * o.fps);
    H5SetAttribute(h5.id(), "/", "codec", o.codec);
    SynthTrackToml toml = SynthTrackTomlOf(outputs, o.fps, o.mm_per_px, "backlit",
                                           0.5 * *std::min_element(m.diameters_px.begin(), m.diameters_px.end()), 0.75 * (o.height_px - 1),
                                           x0, x1, k.diameter_px);
    toml.populations = toml_pops;
    WriteTextAtomic(outputs.toml_path, SynthTrackTomlText(toml), o.force);
  }
  outputs.CommitClip();
  truth_out.Commit();
  fmt::print("wrote {} ({} frames, {}x{} px, {} populations), {} and {}\n", outputs.clip, o.frames, o.width_px, o.height_px, pops.size(),
             outputs.truth_path, outputs.toml_path);
}

// What a clip of a trajectory is made of: frame rate and count, the mapping to pixels, the frame
// size, the grains' (median) diameter, the counting line and the exposure.
struct TrajectoryClipPlan {
  double dt_s, fps;
  int frames;
  video::PixelMapping map;
  double m_per_px;
  int width, height;
  double diameter_px, line_y_px;
  double exposure_s = 0.0;
};

// The frames, mapping, size, diameter and line of a trajectory clip, checked (InputError naming
// the option or the file).
TrajectoryClipPlan PlanTrajectoryClip(const SynthVideoOptions& o, const video::TrajectorySource& trajectory) {
  if (trajectory.frames() < 2)
    throw InputError(fmt::format("{}: {} trajectory frame(s); a video needs at least 2", o.trajectory, trajectory.frames()));
  TrajectoryClipPlan c;
  c.dt_s = trajectory.MedianInterval_s();
  c.fps = 1.0 / c.dt_s;
  c.frames = o.frames_given ? o.frames : static_cast<int>(trajectory.frames());
  if (c.frames < 2 || c.frames > trajectory.frames())
    throw InputError(fmt::format("--frames = {} violates 2 <= frames <= {} (frames in {})", c.frames, trajectory.frames(), o.trajectory));
  const std::vector<double>& box = trajectory.box_m();
  if (box.size() != 2 && (!o.width_given || !o.height_given || !o.origin_y_given))
    throw InputError(fmt::format("{}: no /particles/all/box/edges; give --width-px, --height-px and --origin-y-m", o.trajectory));
  c.map.mm_per_px = o.mm_per_px;
  c.map.origin_x_m = o.origin_x_given ? o.origin_x_m : 0.0;
  c.map.origin_y_m = o.origin_y_given ? o.origin_y_m : box[1];
  std::string why;
  if (!c.map.Validate(&why)) throw InputError("--mm-per-px / --origin: " + why);
  c.m_per_px = o.mm_per_px * 1e-3;
  c.width = o.width_given ? o.width_px : static_cast<int>(std::ceil(box[0] / c.m_per_px)) + 1;
  c.height = o.height_given ? o.height_px : static_cast<int>(std::ceil(box[1] / c.m_per_px)) + 1;
  if (c.width < 16 || c.height < 16 || c.width > 8192 || c.height > 8192)
    throw InputError(fmt::format("frame {}x{} px (from --mm-per-px = {} and the box) violates 16 <= width, height <= 8192", c.width, c.height,
                                 o.mm_per_px));
  std::vector<double> radii = trajectory.radius_m();
  std::nth_element(radii.begin(), radii.begin() + radii.size() / 2, radii.end());
  c.diameter_px = 2.0 * radii[radii.size() / 2] / c.m_per_px;
  if (!(c.diameter_px >= 3.0 && c.diameter_px <= 200.0))
    throw InputError(fmt::format("grain diameter {} px (median radius {} m at --mm-per-px = {}) violates 3 <= diameter_px <= 200",
                                 c.diameter_px, radii[radii.size() / 2], o.mm_per_px));
  c.line_y_px = o.line_given ? (c.map.origin_y_m - o.line_y_m) / c.m_per_px : 0.75 * (c.height - 1);
  if (!(c.line_y_px > 0 && c.line_y_px < c.height - 1))
    throw InputError(fmt::format("--line-y-m = {} m is at y = {} px, outside the frame (0, {})", o.line_y_m, c.line_y_px, c.height - 1));
  return c;
}

// --exposure-s of a trajectory clip: at most the shortest frame interval (only the neighbouring
// frames are interpolated), and it needs the velocities (cubic Hermite interpolation).
double CheckTrajectoryExposure(const SynthVideoOptions& o, const video::TrajectorySource& trajectory) {
  double shortest_interval_s = trajectory.time_s()[1] - trajectory.time_s()[0];
  for (std::size_t k = 2; k < trajectory.time_s().size(); ++k)
    shortest_interval_s = std::min(shortest_interval_s, trajectory.time_s()[k] - trajectory.time_s()[k - 1]);
  const double exposure_s = o.exposure_s;
  if (!(exposure_s >= 0.0 && exposure_s <= shortest_interval_s))
    throw InputError(fmt::format("--exposure-s = {} s violates 0 <= exposure_s <= {} s (the shortest interval between frames of {})",
                                 exposure_s, shortest_interval_s, o.trajectory));
  if (exposure_s > 0.0 && !trajectory.has_velocity())
    throw InputError(fmt::format("{}: no /particles/all/velocity/value of the shape of the positions; --exposure-s needs the velocities "
                                 "to interpolate between frames",
                                 o.trajectory));
  return exposure_s;
}

// Frame `current` (truth t) blurred over the open shutter: the scene at n instants about its time
// (n from the fastest grain in view), positions between the stored frames by cubic Hermite
// interpolation. *most_samples keeps the largest n.
cv::Mat RenderBlurredTrajectoryFrame(const video::TrajectorySource& trajectory, const TrajectoryClipPlan& c, const video::TruthFrame& t,
                                     const std::optional<video::TrajectoryFrame>& previous, const video::TrajectoryFrame& current,
                                     const std::optional<video::TrajectoryFrame>& next, const video::RenderOptions& r, std::mt19937_64& rng,
                                     int* most_samples) {
  const cv::Size size(c.width, c.height);
  double fastest_m_s = 0.0;
  for (std::size_t i = 0; i < t.size(); ++i) {
    const std::size_t id = static_cast<std::size_t>(t.id[i]);
    fastest_m_s = std::max(fastest_m_s, std::hypot(current.vx_m_s[id], current.vy_m_s[id]));
  }
  const int samples = video::ExposureSamples(fastest_m_s * c.exposure_s / c.m_per_px);
  *most_samples = std::max(*most_samples, samples);
  std::vector<video::BeadsAt> instants;
  for (const double t_s : video::ExposureTimes(current.time_s, c.exposure_s, samples)) {
    const video::TrajectoryFrame at =
        video::PositionAt(previous ? &*previous : nullptr, current, next ? &*next : nullptr, t_s, trajectory.radius_m());
    video::BeadsAt beads;
    const video::TruthFrame p = video::ToPixels(at, trajectory.radius_m(), c.map, c.dt_s, size, &beads.diameters_px);
    beads.x_px = p.x_px;
    beads.y_px = p.y_px;
    instants.push_back(std::move(beads));
  }
  return video::RenderExposure(instants, size, r, rng);
}

// Renders the frames of a trajectory clip into `sink` and their truth into `truth`, reading three
// trajectory frames at a time (k - 1, k, k + 1; only k without motion blur). Returns the true net
// crossings of `crossing` (the counting rule of hopper track); *most_samples the exposure instants
// of the most blurred frame.
std::int64_t RenderTrajectoryFrames(const video::TrajectorySource& trajectory, const TrajectoryClipPlan& c, const video::RenderOptions& r,
                                    const CrossingLine& crossing, std::uint64_t seed, bool quiet, video::FrameSink* sink,
                                    video::TruthWriter* truth, int* most_samples) {
  std::int64_t crossings = 0;
  std::mt19937_64 rng(seed + 1);
  std::vector<double> previous_x(trajectory.grains(), std::nan("")), previous_y(trajectory.grains(), std::nan("")), diameters;
  std::optional<video::TrajectoryFrame> previous, next;
  video::TrajectoryFrame current = trajectory.Read(0);
  Progress progress("synth video", c.frames, "frames", quiet);
  for (int f = 0; f < c.frames; ++f) {
    if (f > 0) {
      if (c.exposure_s > 0.0) previous = std::move(current);
      current = next ? std::move(*next) : trajectory.Read(f);
    }
    next.reset();
    if (c.exposure_s > 0.0 && f + 1 < trajectory.frames()) next = trajectory.Read(f + 1);
    video::TruthFrame t = video::ToPixels(current, trajectory.radius_m(), c.map, c.dt_s, cv::Size(c.width, c.height), &diameters);
    if (c.exposure_s > 0.0)
      sink->Write(RenderBlurredTrajectoryFrame(trajectory, c, t, previous, current, next, r, rng, most_samples));
    else
      sink->Write(video::RenderPositions(t.x_px, t.y_px, diameters, cv::Size(c.width, c.height), r, rng));
    std::vector<double> x_now(trajectory.grains(), std::nan("")), y_now(trajectory.grains(), std::nan(""));
    for (std::size_t i = 0; i < t.size(); ++i) {
      const std::size_t id = static_cast<std::size_t>(t.id[i]);
      x_now[id] = t.x_px[i], y_now[id] = t.y_px[i];
      if (std::isfinite(previous_y[id])) crossings += crossing.Crossing(previous_x[id], previous_y[id], t.x_px[i], t.y_px[i]);
    }
    previous_x.swap(x_now);
    previous_y.swap(y_now);
    t.frame = f;
    truth->Write(t);
    progress.Update(f + 1);
  }
  progress.Finish();
  return crossings;
}

// Renders the grains of an H5MD trajectory (see the file comment).
void RunSynthVideoTrajectory(const SynthVideoOptions& o, const AppContext& context) {
  namespace fs = std::filesystem;
  video::Look look;
  if (!video::ParseLook(o.look, &look)) throw InputError(fmt::format("--look = \"{}\" is not one of backlit, frontlit", o.look));
  CheckSynthCodec(o);
  if (o.kinematic_given)
    throw InputError("--trajectory: --fps, --diameter-px, --gap, --v-outlet-m-s and --v-far-m-s come from the trajectory; do not give them");
  CheckSynthBitDepth(o);
  if (!fs::is_regular_file(o.trajectory)) throw InputError(fmt::format("--trajectory {}: no such file", o.trajectory));
  const video::TrajectorySource trajectory(o.trajectory);  // InputError naming file and dataset
  TrajectoryClipPlan c = PlanTrajectoryClip(o, trajectory);
  video::RenderOptions r = SynthRenderOptions(o, look);
  r.exposure_fraction = 0.0;  // the trajectory path samples the exposure itself (RenderExposure)
  if (o.exposure_given)
    throw InputError("--trajectory: --exposure is a fraction of the kinematic frame interval; give the exposure time as --exposure-s");
  std::string why;
  if (!r.Validate(&why)) throw InputError(why);
  c.exposure_s = CheckTrajectoryExposure(o, trajectory);

  const ClipOutputs outputs(o.out, o.codec, o.force);

  const Provenance provenance = CommandProvenance(o.seed);

  const double x0 = 0.0, x1 = c.width - 1.0;
  const CrossingLine crossing{c.line_y_px, x0, x1, /*downstream_below=*/false};  // as hopper track counts
  int most_samples = 1;  // exposure instants of the most blurred frame
  AtomicOutput truth_out(outputs.truth_path, o.force);
  {
    H5File h5 = H5File::Create(truth_out.temp_path());
    WriteProvenance(h5.id(), provenance);
    video::TruthWriter truth(h5.id());
    video::FrameSink sink(outputs.clip_temp, o.codec, cv::Size(c.width, c.height), c.fps);
    const std::int64_t crossings = RenderTrajectoryFrames(trajectory, c, r, crossing, o.seed, context.quiet, &sink, &truth, &most_samples);
    sink.Close();
    const double q_per_frame = static_cast<double>(crossings) / (c.frames - 1);
    WriteTruthClipAttributes(h5.id(), {video::ToString(look), c.diameter_px, o.mm_per_px, c.fps, c.width, c.height, c.frames, x0, x1});
    H5SetAttribute(h5.id(), "/", "line_y_px", c.line_y_px);
    H5SetAttribute(h5.id(), "/", "flow_rate_per_frame", q_per_frame);
    H5SetAttribute(h5.id(), "/", "crossings", crossings);
    H5SetAttribute(h5.id(), "/", "flow_rate_grains_per_s", q_per_frame * c.fps);
    H5SetAttribute(h5.id(), "/", "codec", o.codec);
    H5SetAttribute(h5.id(), "/", "trajectory", o.trajectory);
    H5SetAttribute(h5.id(), "/", "trajectory_t0_s", trajectory.time_s()[0]);
    H5SetAttribute(h5.id(), "/", "origin_x_m", c.map.origin_x_m);
    H5SetAttribute(h5.id(), "/", "origin_y_m", c.map.origin_y_m);
    H5SetAttribute(h5.id(), "/", "exposure_s", c.exposure_s);
    H5SetAttribute(h5.id(), "/", "exposure_samples_max", static_cast<std::int64_t>(most_samples));
    H5SetAttribute(h5.id(), "/", "exposure_interpolation",
                   std::string(c.exposure_s > 0.0 ? "cubic Hermite on positions and velocities; a jump > d moves linearly from the nearer frame"
                                                  : "none"));
    SynthTrackToml toml =
        SynthTrackTomlOf(outputs, c.fps, o.mm_per_px, video::ToString(look), 0.5 * c.diameter_px, c.line_y_px, x0, x1, c.diameter_px);
    toml.source = " from " + fs::path(o.trajectory).filename().string();
    toml.scale_keys = fmt::format("bead_diameter_mm = {}\norigin_px = [{}, {}]\n", c.diameter_px * o.mm_per_px,
                                  0.0 - c.map.origin_x_m / c.m_per_px + 0.0, c.map.origin_y_m / c.m_per_px);
    toml.detect_keys = fmt::format("diameter_px = {}\n", c.diameter_px);
    WriteTextAtomic(outputs.toml_path, SynthTrackTomlText(toml), o.force);
  }
  outputs.CommitClip();
  truth_out.Commit();
  const std::string blur = c.exposure_s > 0.0 ? fmt::format(", exposure {:.6g} s in up to {} instants", c.exposure_s, most_samples) : "";
  fmt::print("wrote {} ({} frames of {}, {}x{} px, {:.6g} fps, {}{}), {} and {}\n", outputs.clip, c.frames, o.trajectory, c.width, c.height,
             c.fps, video::ToString(look), blur, outputs.truth_path, outputs.toml_path);
}

struct SynthCompareOptions {
  std::string truth, tracks;
  double margin_px = -1.0, max_distance_px = -1.0;
};

// Per-frame points of a truth (/truth) or tracks (/tracks) group.
// population >= 0: only the rows of that population (column `group`/population).
std::map<std::int64_t, video::TruthFrame> PointsByFrame(const H5File& file, const std::string& group, int population = -1) {
  for (const char* column : {"/frame", "/x_px", "/y_px"})
    if (!H5Exists(file.id(), group + column))
      throw InputError(fmt::format("{}: dataset {}{} is missing (expected the {} of hopper {})", file.path(), group, column,
                                   group == "/truth" ? "truth.h5" : "tracks.h5", group == "/truth" ? "synth video" : "track"));
  const std::vector<std::int64_t> frame = H5ReadInts(file.id(), group + "/frame");
  const std::vector<double> x = H5ReadDoubles(file.id(), group + "/x_px"), y = H5ReadDoubles(file.id(), group + "/y_px");
  if (x.size() != frame.size() || y.size() != frame.size())
    throw InputError(fmt::format("{}: {}/frame, x_px and y_px have {}, {} and {} rows; expected equal lengths", file.path(), group,
                                 frame.size(), x.size(), y.size()));
  std::vector<std::int64_t> label;
  if (population >= 0) label = H5ReadInts(file.id(), group + "/population");
  std::map<std::int64_t, video::TruthFrame> by_frame;
  for (std::size_t i = 0; i < frame.size(); ++i) {
    video::TruthFrame& f = by_frame[frame[i]];
    f.frame = frame[i];
    if (population >= 0 && (i >= label.size() || label[i] != population)) continue;
    f.frame = frame[i];
    f.id.push_back(static_cast<std::int64_t>(i));
    f.x_px.push_back(x[i]);
    f.y_px.push_back(y[i]);
  }
  return by_frame;
}

// Per population, when both files label their rows (/truth/population, /tracks/population with
// the same names): a true bead counts as found only by a detection of its own population.
void ComparePopulations(const H5File& truth_file, const H5File& tracks_file, cv::Size size, double margin_px) {
  if (!H5Exists(truth_file.id(), "/truth/population") || !H5Exists(tracks_file.id(), "/tracks/population") ||
      !H5HasAttribute(tracks_file.id(), "/tracks/population", "names"))
    return;
  const std::string names = H5GetStringAttribute(truth_file.id(), "/truth/population", "names");
  if (names != H5GetStringAttribute(tracks_file.id(), "/tracks/population", "names"))
    throw InputError(fmt::format("{}: populations \"{}\" but {} has \"{}\"", truth_file.path(), names, tracks_file.path(),
                                 H5GetStringAttribute(tracks_file.id(), "/tracks/population", "names")));
  std::size_t start = 0;
  for (int p = 0; start <= names.size(); ++p) {
    const std::size_t comma = std::min(names.find(',', start), names.size());
    const std::string name = names.substr(start, comma - start);
    start = comma + 1;
    const double d = H5GetDoubleAttribute(truth_file.id(), "/populations/" + name, "diameter_px");
    const auto truth = PointsByFrame(truth_file, "/truth", p);
    const auto tracks = PointsByFrame(tracks_file, "/tracks", p);
    video::TruthMatch total;
    const video::TruthFrame none;
    for (const auto& [frame, t] : truth) {
      const auto it = tracks.find(frame);
      if (it == tracks.end() && !tracks.empty() && frame > tracks.rbegin()->first) break;
      const video::TruthFrame& det = it == tracks.end() ? none : it->second;
      total.Add(video::MatchToTruth(t, det.x_px, det.y_px, size, margin_px, 0.25 * d));
    }
    const double recall = total.truth > 0 ? 100.0 * total.matched / static_cast<double>(total.truth) : 0.0;
    const double precision =
        total.detections > 0 ? 100.0 * (total.detections - total.unmatched_detections) / static_cast<double>(total.detections) : 0.0;
    fmt::print("population {:<8} true {}, found {} ({:.2f} %), detections {} of which false {} (precision {:.2f} %), RMS {:.4f} px\n", name,
               total.truth, total.matched, recall, total.detections, total.unmatched_detections, precision, total.rms_px());
    const std::string flow = "/populations/" + name + "/flow_rate";
    if (H5Exists(tracks_file.id(), flow) && H5HasAttribute(truth_file.id(), "/populations/" + name, "flow_rate_grains_per_s")) {
      const FlowRate q = ReadFlowRateH5(tracks_file.id(), flow, tracks_file.path());
      fmt::print("population {:<8} Q tracked {:.4g} +- {:.2g} grains/s, true {:.4g} grains/s\n", name, q.q_grains_s, q.se_grains_s,
                 H5GetDoubleAttribute(truth_file.id(), "/populations/" + name, "flow_rate_grains_per_s"));
    }
  }
}

void RunSynthCompare(const SynthCompareOptions& o) {
  for (const std::string& path : {o.truth, o.tracks})
    if (!std::filesystem::is_regular_file(path)) throw InputError(fmt::format("{}: no such file", path));
  const H5File truth_file = H5File::OpenRead(o.truth), tracks_file = H5File::OpenRead(o.tracks);
  for (const char* name : {"width_px", "height_px", "diameter_px"})
    if (!H5HasAttribute(truth_file.id(), "/", name))
      throw InputError(fmt::format("{}: root attribute {} is missing (expected the truth.h5 of hopper synth video)", o.truth, name));
  const double diameter_px = H5GetDoubleAttribute(truth_file.id(), "/", "diameter_px");
  const cv::Size size(static_cast<int>(H5GetDoubleAttribute(truth_file.id(), "/", "width_px")),
                      static_cast<int>(H5GetDoubleAttribute(truth_file.id(), "/", "height_px")));
  const double margin_px = o.margin_px >= 0.0 ? o.margin_px : diameter_px;
  const double max_distance_px = o.max_distance_px > 0.0 ? o.max_distance_px : 0.25 * diameter_px;
  if (!(max_distance_px < 0.5 * diameter_px * 1.0001))
    throw InputError(fmt::format("--max-distance-px = {} violates max_distance_px <= d / 2 = {} (pairs would not be unique)", max_distance_px,
                                 0.5 * diameter_px));
  const auto truth = PointsByFrame(truth_file, "/truth");
  const auto tracks = PointsByFrame(tracks_file, "/tracks");
  if (truth.empty() || tracks.empty())
    throw InputError(fmt::format("{}: no rows to compare ({} truth frames, {} tracked frames)", truth.empty() ? o.truth : o.tracks,
                                 truth.size(), tracks.size()));
  video::TruthMatch total;
  std::int64_t frames = 0;
  const video::TruthFrame none;
  for (const auto& [frame, t] : truth) {
    const auto it = tracks.find(frame);
    if (it == tracks.end() && frame > tracks.rbegin()->first) break;  // the tracked part of the clip ended (max_frames)
    const video::TruthFrame& d = it == tracks.end() ? none : it->second;
    total.Add(video::MatchToTruth(t, d.x_px, d.y_px, size, margin_px, max_distance_px));
    ++frames;
  }
  const double mm_per_px =
      H5HasAttribute(truth_file.id(), "/", "mm_per_px") ? H5GetDoubleAttribute(truth_file.id(), "/", "mm_per_px") : std::nan("");
  const double found = total.truth > 0 ? 100.0 * static_cast<double>(total.matched) / static_cast<double>(total.truth) : 0.0;
  fmt::print("frames compared     {}\n", frames);
  fmt::print("true beads          {} (centres at least {:.3g} px inside the frame)\n", total.truth, margin_px);
  fmt::print("found               {} ({:.2f} %, within {:.3g} px), false detections {} of {}\n", total.matched, found, max_distance_px,
             total.unmatched_detections, total.detections);
  const double n = static_cast<double>(std::max<std::int64_t>(total.matched, 1));
  fmt::print("RMS error           {:.4f} px ({:.4f} mm); mean offset ({:+.4f}, {:+.4f}) px\n", total.rms_px(), total.rms_px() * mm_per_px,
             total.sum_dx_px / n, total.sum_dy_px / n);
  ComparePopulations(truth_file, tracks_file, size, margin_px);
  if (H5Exists(tracks_file.id(), "/flow_rate")) {
    const double tracked = H5GetDoubleAttribute(tracks_file.id(), "/flow_rate", "crossings");
    const FlowRate flow = ReadFlowRateH5(tracks_file.id(), "/flow_rate", tracks_file.path());
    const double q = flow.q_grains_s, q_se = flow.se_grains_s;
    std::string true_text = H5HasAttribute(truth_file.id(), "/", "crossings")
                                ? fmt::format("{:.0f}", H5GetDoubleAttribute(truth_file.id(), "/", "crossings"))
                                : std::string("-");
    if (H5HasAttribute(truth_file.id(), "/", "flow_rate_grains_per_s"))
      true_text += fmt::format(" ({:.4g} grains/s)", H5GetDoubleAttribute(truth_file.id(), "/", "flow_rate_grains_per_s"));
    fmt::print("outlet crossings    tracked {:.0f} (Q = {:.4g} +- {:.2g} grains/s), true {}\n", tracked, q, q_se, true_text);
  }
}

}  // namespace

void RegisterSynthVideo(CLI::App& synth, AppContext& context) {
  auto o = std::make_shared<SynthVideoOptions>();
  CLI::App* cmd = synth.add_subcommand("video", "render a synthetic bead video (back-lit or front-lit) with exact truth and a track.toml");
  cmd->add_option("-o,--out", o->out, "output directory (clip, truth.h5, track.toml)")->required();
  cmd->add_option("--look", o->look, "backlit (dark discs on a bright background) or frontlit (bright specular spot on a darker disc)")
      ->capture_default_str();
  cmd->add_option("--codec", o->codec, "ffv1 (lossless .mkv), mjpg (compressed .avi) or png (image sequence)")->capture_default_str();
  cmd->add_option("--frames", o->frames, "number of frames")->capture_default_str();
  cmd->add_option("--width-px", o->width_px, "frame width [px]")->capture_default_str();
  cmd->add_option("--height-px", o->height_px, "frame height [px]")->capture_default_str();
  cmd->add_option("--diameter-px", o->diameter_px, "bead diameter [px]")->capture_default_str();
  cmd->add_option("--mm-per-px", o->mm_per_px, "pixel scale [mm/px]")->capture_default_str();
  cmd->add_option("--fps", o->fps, "frame rate [frames/s]")->capture_default_str();
  cmd->add_option("--v-outlet-m-s", o->v_outlet_m_s, "downward speed at the outlet centre [m/s]")->capture_default_str();
  cmd->add_option("--v-far-m-s", o->v_far_m_s, "downward speed far from the outlet [m/s]")->capture_default_str();
  cmd->add_option("--gap", o->gap, "extra spacing between neighbours as a fraction of the diameter")->capture_default_str();
  cmd->add_option("--noise", o->noise, "read noise [grey levels, 8-bit scale] (shot noise is added)")->capture_default_str();
  cmd->add_option("--psf-sigma-px", o->psf_sigma_px, "optical blur [px]")->capture_default_str();
  cmd->add_option("--exposure", o->exposure, "motion blur: open-shutter fraction of the frame interval (0..1)")->capture_default_str();
  cmd->add_option("--exposure-s", o->exposure_s,
                  "motion blur: open-shutter time [s] centred on each frame (with --trajectory: at most the shortest trajectory "
                  "interval; positions between frames by cubic Hermite interpolation)");
  cmd->add_option("--illumination-gradient", o->illumination_gradient, "relative illumination change across the frame")
      ->capture_default_str();
  cmd->add_option("--bit-depth", o->bit_depth, "8 or 16 (16 needs --codec png)")->capture_default_str();
  cmd->add_option("--dark-line-y-px", o->dark_line_y_px,
                  "draw a horizontal dark line (not a bead: a water line, a plate edge) at this y [px], as dark as a bead; repeatable");
  cmd->add_option("--dark-line-width-px", o->dark_line_width_px, "width of the dark lines [px]")->capture_default_str();
  cmd->add_option("--dark-edge-px", o->dark_edge_px, "darken a strip of this width [px] along the left border (a dark frame edge)");
  cmd->add_option("--population", o->populations,
                  "NAME:DIAMETER_PX:LOOK:FRACTION, repeatable: a flow of several bead populations (LOOK opaque or glass, the lens "
                  "look; FRACTION the number fraction), e.g. --population large:12:opaque:0.6 --population small:8:glass:0.4; "
                  "back-lit, no motion blur; --diameter-px is then not used");
  cmd->add_option("--seed", o->seed, "random seed (column phases, noise)")->capture_default_str();
  cmd->add_flag("--force", o->force, "overwrite existing outputs");
  cmd->add_option("--trajectory", o->trajectory,
                  "render the grains of this H5MD trajectory (hopper sim's trajectory.h5) instead of the kinematic model; "
                  "fps = 1 / trajectory interval, --frames defaults to all, frame size to the box at --mm-per-px");
  cmd->add_option("--origin-x-m", o->origin_x_m, "--trajectory: x [m] imaged at the centre of pixel column 0 (default 0, the left wall)");
  cmd->add_option("--origin-y-m", o->origin_y_m, "--trajectory: y [m, up] imaged at the centre of pixel row 0 (default: the box top)");
  cmd->add_option("--line-y-m", o->line_y_m,
                  "--trajectory: y [m, up] of the counting line for the true flow rate and track.toml [outlet] (default: 3/4 of the frame height)");
  cmd->callback([o, cmd, &context] {
    o->frames_given = cmd->count("--frames") > 0;
    o->width_given = cmd->count("--width-px") > 0;
    o->height_given = cmd->count("--height-px") > 0;
    o->origin_x_given = cmd->count("--origin-x-m") > 0;
    o->origin_y_given = cmd->count("--origin-y-m") > 0;
    o->line_given = cmd->count("--line-y-m") > 0;
    o->exposure_given = cmd->count("--exposure") > 0;
    o->exposure_s_given = cmd->count("--exposure-s") > 0;
    o->kinematic_given = cmd->count("--fps") + cmd->count("--diameter-px") + cmd->count("--gap") + cmd->count("--v-outlet-m-s") +
                             cmd->count("--v-far-m-s") > 0;
    RunSynthVideo(*o, context);
  });

  auto c = std::make_shared<SynthCompareOptions>();
  CLI::App* compare = synth.add_subcommand("compare", "compare the tracks of hopper track with the truth of hopper synth video");
  compare->add_option("--truth", c->truth, "truth.h5 written by hopper synth video")->required();
  compare->add_option("--tracks", c->tracks, "tracks.h5 written by hopper track")->required();
  compare->add_option("--margin-px", c->margin_px, "count beads whose centre is at least this far inside the frame [px] (default: d)");
  compare->add_option("--max-distance-px", c->max_distance_px, "largest detection-truth distance of a pair [px] (default: d / 4)");
  compare->callback([c] { RunSynthCompare(*c); });
}

}  // namespace hopper::apps
