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
// layout; flow_rate_per_frame counts the true downward crossings of the line --line-y-m.
#include <fmt/format.h>

#include <filesystem>
#include <random>
#include <string>

#include "commands.hpp"
#include "core/error.hpp"
#include "core/h5.hpp"
#include "core/output.hpp"
#include "core/provenance.hpp"
#include "exp/video/frame_source.hpp"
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
  double illumination_gradient = 0.15;
  int bit_depth = 8;
  std::uint64_t seed = 1;
  bool force = false;
  // --trajectory mode.
  std::string trajectory;
  double origin_x_m = 0.0, origin_y_m = 0.0, line_y_m = 0.0;
  bool frames_given = false, width_given = false, height_given = false, origin_x_given = false, origin_y_given = false,
       line_given = false, kinematic_given = false;
};

void RunSynthVideoTrajectory(const SynthVideoOptions& o, const AppContext& context);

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

void RunSynthVideo(const SynthVideoOptions& o, const AppContext& context) {
  namespace fs = std::filesystem;
  if (!o.trajectory.empty()) return RunSynthVideoTrajectory(o, context);
  video::Look look;
  if (!video::ParseLook(o.look, &look)) throw InputError(fmt::format("--look = \"{}\" is not one of backlit, frontlit", o.look));
  if (o.codec != "ffv1" && o.codec != "mjpg" && o.codec != "png")
    throw InputError(fmt::format("--codec = \"{}\" is not one of ffv1, mjpg, png", o.codec));
  if (o.frames < 2 || o.frames > 100000) throw InputError(fmt::format("--frames = {} violates 2 <= frames <= 100000", o.frames));
  if (!(o.mm_per_px > 0 && o.fps > 0)) throw InputError(fmt::format("--mm-per-px = {} and --fps = {} must be > 0", o.mm_per_px, o.fps));
  if (o.bit_depth == 16 && o.codec != "png") throw InputError("--bit-depth 16 needs --codec png (FFV1/MJPG frames are 8 bit here)");

  video::KinematicOptions k;
  k.width_px = o.width_px;
  k.height_px = o.height_px;
  k.diameter_px = o.diameter_px;
  k.gap = o.gap;
  const double px_frame_per_m_s = 1e3 / o.mm_per_px / o.fps;
  k.v_outlet_px_frame = o.v_outlet_m_s * px_frame_per_m_s;
  k.v_far_px_frame = o.v_far_m_s * px_frame_per_m_s;
  video::RenderOptions r;
  r.look = look;
  r.bit_depth = o.bit_depth;
  if (look == video::Look::kFrontLit) r.background_level = 40.0;
  r.read_noise = o.noise;
  r.psf_sigma_px = o.psf_sigma_px;
  r.exposure_fraction = o.exposure;
  r.illumination_gradient = o.illumination_gradient;
  std::string why;
  if (!r.Validate(&why)) throw InputError(why);
  const video::KinematicFlow flow(k, o.seed);  // InputError if invalid

  const ClipOutputs outputs(o.out, o.codec, o.force);
  const std::string& clip = outputs.clip;
  const std::string& clip_temp = outputs.clip_temp;
  const std::string& truth_path = outputs.truth_path;
  const std::string& toml_path = outputs.toml_path;

  Provenance provenance = MakeProvenance();
  provenance.command = CommandLine();
  provenance.seed = o.seed;

  AtomicOutput truth_out(truth_path, o.force);
  {
    H5File h5 = H5File::Create(truth_out.temp_path());
    WriteProvenance(h5.id(), provenance);
    video::TruthWriter truth(h5.id());
    video::FrameSink sink(clip_temp, o.codec, cv::Size(o.width_px, o.height_px), o.fps);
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
    H5SetAttribute(h5.id(), "/", "look", std::string(video::ToString(look)));
    H5SetAttribute(h5.id(), "/", "diameter_px", o.diameter_px);
    H5SetAttribute(h5.id(), "/", "mm_per_px", o.mm_per_px);
    H5SetAttribute(h5.id(), "/", "fps", o.fps);
    H5SetAttribute(h5.id(), "/", "width_px", static_cast<std::int64_t>(o.width_px));
    H5SetAttribute(h5.id(), "/", "height_px", static_cast<std::int64_t>(o.height_px));
    H5SetAttribute(h5.id(), "/", "frames", static_cast<std::int64_t>(o.frames));
    H5SetAttribute(h5.id(), "/", "outlet_x0_px", x0);
    H5SetAttribute(h5.id(), "/", "outlet_x1_px", x1);
    H5SetAttribute(h5.id(), "/", "flow_rate_per_frame", flow.FlowRatePerFrame(x0, x1));
    H5SetAttribute(h5.id(), "/", "flow_rate_grains_per_s", flow.FlowRatePerFrame(x0, x1) * o.fps);
    H5SetAttribute(h5.id(), "/", "v_outlet_m_s", o.v_outlet_m_s);
    H5SetAttribute(h5.id(), "/", "v_far_m_s", o.v_far_m_s);
    H5SetAttribute(h5.id(), "/", "codec", o.codec);
    const std::string toml = fmt::format(
        "# Tracks {clip} (written by hopper synth video; truth in truth.h5)\n"
        "[video]\nfps = {fps}\n\n"
        "[scale]\nmm_per_px = {mm}\nbead_diameter_mm = {dmm}\n\n"
        "[detect]\nlook = \"{look}\"\ndiameter_px = {d}\n\n"
        "[link]\nsearch_radius_px = {sr}\nmemory_frames = 2\n\n"
        "[outlet]\ny_px = {oy}\nx0_px = {x0}\nx1_px = {x1}\n\n"
        "[fields]\ncell_mm = {cell}\nkernel = \"lucy\"\nwidth_mm = {cw}\nblock_frames = 20\n",
        fmt::arg("clip", fs::path(clip).filename().string()), fmt::arg("fps", o.fps), fmt::arg("mm", o.mm_per_px),
        fmt::arg("dmm", o.diameter_px * o.mm_per_px), fmt::arg("look", video::ToString(look)), fmt::arg("d", o.diameter_px),
        fmt::arg("sr", 0.5 * o.diameter_px), fmt::arg("oy", 0.75 * (o.height_px - 1)), fmt::arg("x0", x0), fmt::arg("x1", x1),
        fmt::arg("cell", 2.0 * o.diameter_px * o.mm_per_px), fmt::arg("cw", 2.0 * o.diameter_px * o.mm_per_px));
    WriteTextAtomic(toml_path, toml, o.force);
  }
  outputs.CommitClip();
  truth_out.Commit();
  fmt::print("wrote {} ({} frames, {}x{} px, {}), {} and {}\n", clip, o.frames, o.width_px, o.height_px, video::ToString(look), truth_path,
             toml_path);
}

// Renders the grains of an H5MD trajectory (see the file comment).
void RunSynthVideoTrajectory(const SynthVideoOptions& o, const AppContext& context) {
  namespace fs = std::filesystem;
  video::Look look;
  if (!video::ParseLook(o.look, &look)) throw InputError(fmt::format("--look = \"{}\" is not one of backlit, frontlit", o.look));
  if (o.codec != "ffv1" && o.codec != "mjpg" && o.codec != "png")
    throw InputError(fmt::format("--codec = \"{}\" is not one of ffv1, mjpg, png", o.codec));
  if (o.kinematic_given)
    throw InputError("--trajectory: --fps, --diameter-px, --gap, --v-outlet-m-s and --v-far-m-s come from the trajectory; do not give them");
  if (o.bit_depth == 16 && o.codec != "png") throw InputError("--bit-depth 16 needs --codec png (FFV1/MJPG frames are 8 bit here)");
  if (!fs::is_regular_file(o.trajectory)) throw InputError(fmt::format("--trajectory {}: no such file", o.trajectory));
  const video::TrajectorySource trajectory(o.trajectory);  // InputError naming file and dataset
  if (trajectory.frames() < 2)
    throw InputError(fmt::format("{}: {} trajectory frame(s); a video needs at least 2", o.trajectory, trajectory.frames()));
  const double dt_s = trajectory.MedianInterval_s();
  const double fps = 1.0 / dt_s;
  const int frames = o.frames_given ? o.frames : static_cast<int>(trajectory.frames());
  if (frames < 2 || frames > trajectory.frames())
    throw InputError(fmt::format("--frames = {} violates 2 <= frames <= {} (frames in {})", frames, trajectory.frames(), o.trajectory));

  const std::vector<double>& box = trajectory.box_m();
  if (box.size() != 2 && (!o.width_given || !o.height_given || !o.origin_y_given))
    throw InputError(fmt::format("{}: no /particles/all/box/edges; give --width-px, --height-px and --origin-y-m", o.trajectory));
  video::PixelMapping map;
  map.mm_per_px = o.mm_per_px;
  map.origin_x_m = o.origin_x_given ? o.origin_x_m : 0.0;
  map.origin_y_m = o.origin_y_given ? o.origin_y_m : box[1];
  std::string why;
  if (!map.Validate(&why)) throw InputError("--mm-per-px / --origin: " + why);
  const double m_per_px = o.mm_per_px * 1e-3;
  const int width = o.width_given ? o.width_px : static_cast<int>(std::ceil(box[0] / m_per_px)) + 1;
  const int height = o.height_given ? o.height_px : static_cast<int>(std::ceil(box[1] / m_per_px)) + 1;
  if (width < 16 || height < 16 || width > 8192 || height > 8192)
    throw InputError(fmt::format("frame {}x{} px (from --mm-per-px = {} and the box) violates 16 <= width, height <= 8192", width, height,
                                 o.mm_per_px));
  std::vector<double> radii = trajectory.radius_m();
  std::nth_element(radii.begin(), radii.begin() + radii.size() / 2, radii.end());
  const double diameter_px = 2.0 * radii[radii.size() / 2] / m_per_px;
  if (!(diameter_px >= 3.0 && diameter_px <= 200.0))
    throw InputError(fmt::format("grain diameter {} px (median radius {} m at --mm-per-px = {}) violates 3 <= diameter_px <= 200",
                                 diameter_px, radii[radii.size() / 2], o.mm_per_px));
  const double line_y_px = o.line_given ? (map.origin_y_m - o.line_y_m) / m_per_px : 0.75 * (height - 1);
  if (!(line_y_px > 0 && line_y_px < height - 1))
    throw InputError(fmt::format("--line-y-m = {} m is at y = {} px, outside the frame (0, {})", o.line_y_m, line_y_px, height - 1));

  video::RenderOptions r;
  r.look = look;
  r.bit_depth = o.bit_depth;
  if (look == video::Look::kFrontLit) r.background_level = 40.0;
  r.read_noise = o.noise;
  r.psf_sigma_px = o.psf_sigma_px;
  r.exposure_fraction = 0.0;  // motion blur needs positions between trajectory frames
  r.illumination_gradient = o.illumination_gradient;
  if (o.exposure > 0) throw InputError("--exposure (motion blur) is not available with --trajectory");
  if (!r.Validate(&why)) throw InputError(why);

  const ClipOutputs outputs(o.out, o.codec, o.force);
  const std::string& clip = outputs.clip;
  const std::string& clip_temp = outputs.clip_temp;
  const std::string& truth_path = outputs.truth_path;
  const std::string& toml_path = outputs.toml_path;

  Provenance provenance = MakeProvenance();
  provenance.command = CommandLine();
  provenance.seed = o.seed;

  const double x0 = 0.0, x1 = width - 1.0;
  std::int64_t crossings = 0;
  AtomicOutput truth_out(truth_path, o.force);
  {
    H5File h5 = H5File::Create(truth_out.temp_path());
    WriteProvenance(h5.id(), provenance);
    video::TruthWriter truth(h5.id());
    video::FrameSink sink(clip_temp, o.codec, cv::Size(width, height), fps);
    std::mt19937_64 rng(o.seed + 1);
    std::vector<double> previous_y(trajectory.grains(), std::nan("")), diameters;
    Progress progress("synth video", frames, "frames", context.quiet);
    for (int f = 0; f < frames; ++f) {
      video::TruthFrame t = video::ToPixels(trajectory.Read(f), trajectory.radius_m(), map, dt_s, cv::Size(width, height), &diameters);
      sink.Write(video::RenderPositions(t.x_px, t.y_px, diameters, cv::Size(width, height), r, rng));
      std::vector<double> y_now(trajectory.grains(), std::nan(""));
      for (std::size_t i = 0; i < t.size(); ++i) {
        const std::size_t id = static_cast<std::size_t>(t.id[i]);
        y_now[id] = t.y_px[i];
        if (previous_y[id] < line_y_px && t.y_px[i] >= line_y_px && t.x_px[i] >= x0 && t.x_px[i] <= x1) ++crossings;
      }
      previous_y.swap(y_now);
      t.frame = f;
      truth.Write(t);
      progress.Update(f + 1);
    }
    progress.Finish();
    sink.Close();
    const double q_per_frame = static_cast<double>(crossings) / (frames - 1);
    H5SetAttribute(h5.id(), "/", "look", std::string(video::ToString(look)));
    H5SetAttribute(h5.id(), "/", "diameter_px", diameter_px);
    H5SetAttribute(h5.id(), "/", "mm_per_px", o.mm_per_px);
    H5SetAttribute(h5.id(), "/", "fps", fps);
    H5SetAttribute(h5.id(), "/", "width_px", static_cast<std::int64_t>(width));
    H5SetAttribute(h5.id(), "/", "height_px", static_cast<std::int64_t>(height));
    H5SetAttribute(h5.id(), "/", "frames", static_cast<std::int64_t>(frames));
    H5SetAttribute(h5.id(), "/", "outlet_x0_px", x0);
    H5SetAttribute(h5.id(), "/", "outlet_x1_px", x1);
    H5SetAttribute(h5.id(), "/", "line_y_px", line_y_px);
    H5SetAttribute(h5.id(), "/", "flow_rate_per_frame", q_per_frame);
    H5SetAttribute(h5.id(), "/", "flow_rate_grains_per_s", q_per_frame * fps);
    H5SetAttribute(h5.id(), "/", "codec", o.codec);
    H5SetAttribute(h5.id(), "/", "trajectory", o.trajectory);
    H5SetAttribute(h5.id(), "/", "trajectory_t0_s", trajectory.time_s()[0]);
    H5SetAttribute(h5.id(), "/", "origin_x_m", map.origin_x_m);
    H5SetAttribute(h5.id(), "/", "origin_y_m", map.origin_y_m);
    const std::string toml = fmt::format(
        "# Tracks {clip} (written by hopper synth video from {traj}; truth in truth.h5)\n"
        "[video]\nfps = {fps}\n\n"
        "[scale]\nmm_per_px = {mm}\nbead_diameter_mm = {dmm}\norigin_px = [{ox}, {oy0}]\n\n"
        "[detect]\nlook = \"{look}\"\ndiameter_px = {d}\n\n"
        "[link]\nsearch_radius_px = {sr}\nmemory_frames = 2\n\n"
        "[outlet]\ny_px = {oy}\nx0_px = {x0}\nx1_px = {x1}\n\n"
        "[fields]\ncell_mm = {cell}\nkernel = \"lucy\"\nwidth_mm = {cw}\nblock_frames = 20\n",
        fmt::arg("clip", fs::path(clip).filename().string()), fmt::arg("traj", fs::path(o.trajectory).filename().string()),
        fmt::arg("fps", fps), fmt::arg("mm", o.mm_per_px), fmt::arg("dmm", diameter_px * o.mm_per_px),
        fmt::arg("ox", 0.0 - map.origin_x_m / m_per_px + 0.0), fmt::arg("oy0", map.origin_y_m / m_per_px), fmt::arg("look", video::ToString(look)),
        fmt::arg("d", diameter_px), fmt::arg("sr", 0.5 * diameter_px), fmt::arg("oy", line_y_px), fmt::arg("x0", x0), fmt::arg("x1", x1),
        fmt::arg("cell", 2.0 * diameter_px * o.mm_per_px), fmt::arg("cw", 2.0 * diameter_px * o.mm_per_px));
    WriteTextAtomic(toml_path, toml, o.force);
  }
  outputs.CommitClip();
  truth_out.Commit();
  fmt::print("wrote {} ({} frames of {}, {}x{} px, {:.6g} fps, {}), {} and {}\n", clip, frames, o.trajectory, width, height, fps,
             video::ToString(look), truth_path, toml_path);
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
  cmd->add_option("--illumination-gradient", o->illumination_gradient, "relative illumination change across the frame")
      ->capture_default_str();
  cmd->add_option("--bit-depth", o->bit_depth, "8 or 16 (16 needs --codec png)")->capture_default_str();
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
    o->kinematic_given = cmd->count("--fps") + cmd->count("--diameter-px") + cmd->count("--gap") + cmd->count("--v-outlet-m-s") +
                             cmd->count("--v-far-m-s") > 0;
    RunSynthVideo(*o, context);
  });
}

}  // namespace hopper::apps
