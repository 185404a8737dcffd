// hopper track VIDEO --config track.toml: detects and tracks the beads of a video (a file that
// OpenCV's FFmpeg backend reads, or a directory of PNG/TIFF images) and writes the tracks, the
// coarse-grained velocity / packing-fraction field and the outlet flow rate.
//
// Outputs (--out FILE.h5, default <video name>_tracks.h5 in the current directory):
//   FILE.h5     tracks, per-frame counts, fields, flow rate, provenance (exp/video/track_io.hpp)
//   FILE.json   summary: frames, beads per frame, candidates rejected by the bead model's goodness
//               of fit, detections of beads cut by the border, tracks, mean track length,
//               frames/s processed (the pipeline) and end to end (the whole command's wall time,
//               start-up included: startup_s, wall_s, cpu_s), Q ± se (grains/s), provenance; with
//               [[population]] tables `populations`: per population name, look, diameter,
//               detections, tracks, Q ± se
// A summary is also printed on stdout. Configuration keys: exp/video/tracking.hpp, docs/video.md.
// Exit status: 0 ok; 2 bad input (unreadable, truncated or mismatched video, bad key, a mask that
// keeps nearly nothing, a scale that makes no sense, a bead size that matches nothing in the first
// frame) with nothing written; existing outputs are kept unless --force.
#include <fmt/format.h>

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "commands.hpp"
#include "core/config.hpp"
#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/machine.hpp"
#include "core/output.hpp"
#include "cg/profile_io.hpp"
#include "command_provenance.hpp"
#include "core/provenance.hpp"
#include "exp/video/tracking.hpp"
#include "progress.hpp"

namespace hopper::apps {
namespace {

// Wall time since this process started [s] (the kernel's start time in /proc/self/stat against
// /proc/uptime, 1/100 s resolution), so that the start-up before main (loading the shared
// libraries) counts; -1 where /proc is not available.
double SecondsSinceProcessStart() {
  std::ifstream stat("/proc/self/stat"), uptime("/proc/uptime");
  std::string line;
  double up = 0.0;
  if (!std::getline(stat, line) || !(uptime >> up)) return -1.0;
  const auto paren = line.rfind(')');
  if (paren == std::string::npos) return -1.0;
  std::istringstream fields(line.substr(paren + 2));
  std::string field;
  for (int i = 3; i <= 22 && fields >> field; ++i)
    if (i == 22) return up - std::stod(field) / static_cast<double>(sysconf(_SC_CLK_TCK));
  return -1.0;
}

struct TrackCliOptions {
  std::string video;
  std::string config;
  std::string out;
  bool force = false;
};

void RunTrack(const TrackCliOptions& cli, const AppContext& context) {
  namespace fs = std::filesystem;
  const auto entered = std::chrono::steady_clock::now();
  const double startup_s = SecondsSinceProcessStart();  // before this function: mostly loading the shared libraries
  const ConfigFile config = ConfigFile::Load(cli.config);
  const std::string video = cli.video.empty() ? video::VideoFromConfig(config) : cli.video;
  if (video.empty())
    throw InputError(fmt::format("no video: give it on the command line or as [video] frames = \"dir/*.tif\" in {}", config.path()));
  std::string stem = fs::path(video).filename().replace_extension("").string();
  if (stem.find_first_of("*?[") != std::string::npos) stem = fs::path(video).parent_path().filename().string();
  const std::string h5_path = cli.out.empty() ? (stem.empty() ? std::string("frames") : stem) + "_tracks.h5" : cli.out;
  const std::string json_path = fs::path(h5_path).replace_extension(".json").string();
  CheckOutputWritable(h5_path, cli.force);
  // With an [outlet]: FILE_outlet_profile.csv, v_y, phi and number flux per bin across the outlet,
  // raw and normalised (exp/video/outlet_profile.hpp; also /outlet_profile in FILE.h5 and the
  // centre values and Janda nu under "outlet_profile" in FILE.json).
  const std::string profile_path = (fs::path(h5_path).parent_path() / (fs::path(h5_path).stem().string() + "_outlet_profile.csv")).string();
  CheckOutputWritable(profile_path, cli.force);
  CheckOutputWritable(json_path, cli.force);
  video::FrameSource source(video);
  const video::TrackOptions options = video::ReadTrackOptions(config, source);

  const Provenance provenance = CommandProvenance(config.path(), config.text());

  CreateParentDirectories(h5_path);
  AtomicOutput h5(h5_path, cli.force);
  std::int64_t total = source.frame_count() > 0 ? source.frame_count() - options.first_frame : 0;
  if (options.max_frames > 0 && (total <= 0 || total > options.max_frames)) total = options.max_frames;
  Progress progress("track", static_cast<double>(total > 0 ? total : 1), "frames", context.quiet || total <= 0);
  const video::TrackSummary s = video::RunTracking(source, options, h5.temp_path(), provenance,
                                                   [&](std::int64_t done) { progress.Update(static_cast<double>(done)); });
  progress.Finish();

  nlohmann::json j;
  j["video"] = video;
  j["frames"] = s.frames;
  j["fps"] = options.scale.fps;
  j["mm_per_px"] = options.scale.m_per_px * 1e3;
  j["detections"] = s.detections;
  j["beads_per_frame"] = s.beads_per_frame;
  j["rejected_misfit"] = s.rejected_misfit;
  j["max_misfit"] = options.locate.max_misfit;
  j["partial_detections"] = s.partial_detections;
  j["tracks"] = s.tracks;
  j["links"] = s.links;
  j["gap_links"] = s.link_stats.gap_links;
  j["mean_track_length_frames"] = s.mean_track_length;
  j["frames_per_s_processed"] = s.frames_per_s;
  // The whole command as a user meets it: start-up, reading the configuration, the pipeline and
  // the outputs (the JSON's own writing excepted), and the CPU time of all threads.
  auto wall_now = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - entered).count() + std::max(0.0, startup_s);
  };
  j["startup_s"] = startup_s;
  if (s.has_flow) {
    nlohmann::json flow = {{"crossings", s.flow.crossings}, {"duration_s", s.flow.duration_s}, {"block_frames", s.flow.block_frames}};
    AddFlowRateJson(s.flow.Block(), &flow);  // the schema's flow-rate block (docs/formats.md)
    j["flow_rate"] = flow;
  }
  // Per [[population]]: detections, tracks, partial detections and, with an [outlet], its flow rate.
  for (std::size_t i = 0; i < s.populations.size(); ++i) {
    const video::PopulationSummary& p = s.populations[i];
    const video::Population& config = options.locate.populations[i];
    nlohmann::json pj = {{"name", p.name},
                         {"look", video::ToString(config.look)},
                         {"diameter_px", config.diameter_px},
                         {"diameter_mm", config.diameter_m * 1e3},
                         {"detections", p.detections},
                         {"beads_per_frame", static_cast<double>(p.detections) / s.frames},
                         {"tracks", p.tracks},
                         {"partial_detections", p.partial_detections}};
    if (s.has_flow) {
      nlohmann::json flow = {{"crossings", p.flow.crossings}};
      AddFlowRateJson(p.flow.Block(), &flow);
      pj["flow_rate"] = flow;
    }
    j["populations"].push_back(pj);
  }
  j["outputs"] = {{"h5", h5_path}};
  if (s.has_flow) {
    const cg::OutletProfile& p = s.profile.profile;
    j["outlet_profile"] = {{"ok", s.profile.ok},
                           {"message", s.profile.message},
                           {"bins", p.x_m.size()},
                           {"bin_mm", s.profile.bin_m * 1e3},
                           {"band_mm", s.profile.options.band_m * 1e3},
                           {"phi_c", p.phi_c},
                           {"vy_c_m_s", p.vy_c_m_s},
                           {"janda", cg::ToJson(s.profile.janda)}};
    j["outputs"]["outlet_profile_csv"] = profile_path;
  }
  j["provenance"] = ToJson(provenance);
  h5.Commit();
  if (s.has_flow) video::WriteOutletProfileCsv(profile_path, s.profile, cli.force);
  const double wall_s = wall_now(), cpu_s = ProcessCpuSeconds();
  const double end_to_end = wall_s > 0 ? static_cast<double>(s.frames) / wall_s : 0.0;
  j["wall_s"] = wall_s;
  j["cpu_s"] = cpu_s;
  j["frames_per_s_end_to_end"] = end_to_end;
  WriteJsonAtomic(json_path, j, cli.force);

  fmt::print("frames              {}\n", s.frames);
  fmt::print("beads per frame     {:.1f}\n", s.beads_per_frame);
  fmt::print("rejected (misfit)   {} candidates the bead model did not fit (detect.max_misfit = {})\n", s.rejected_misfit,
             options.locate.max_misfit);
  fmt::print("partial             {} detections of beads cut by the frame border\n", s.partial_detections);
  for (const video::PopulationSummary& p : s.populations)
    fmt::print("population {:<8} {:.1f} beads per frame, {} tracks{}\n", p.name, static_cast<double>(p.detections) / s.frames, p.tracks,
               s.has_flow ? fmt::format(", Q = {:.1f} +- {:.1f} grains/s ({} crossings)", p.flow.q_grains_s, p.flow.q_se_grains_s, p.flow.crossings)
                          : std::string());
  fmt::print("tracks              {}\n", s.tracks);
  fmt::print("mean track length   {:.1f} frames\n", s.mean_track_length);
  fmt::print("frames/s processed  {:.1f} (decode, detect, link, write)\n", s.frames_per_s);
  fmt::print("frames/s end to end {:.1f} (the whole command: {:.2f} s wall, of which {:.2f} s start-up; {:.2f} CPU-s, {:.1f} CPU-ms/frame)\n",
             end_to_end, wall_s, std::max(0.0, startup_s), cpu_s, 1e3 * cpu_s / static_cast<double>(std::max<std::int64_t>(1, s.frames)));
  if (s.has_flow)
    fmt::print("flow rate Q         {:.1f} +- {:.1f} grains/s ({} crossings in {:.4g} s)\n", s.flow.q_grains_s, s.flow.q_se_grains_s,
               s.flow.crossings, s.flow.duration_s);
  if (s.has_flow) {
    const cg::OutletProfile& p = s.profile.profile;
    fmt::print("outlet profile      {} bins, v_c = {:.3g} +- {:.2g} m/s, phi_c = {:.3g} +- {:.2g}{}\n", p.x_m.size(), p.vy_c_m_s,
               p.vy_c_m_s_se, p.phi_c, p.phi_c_se, s.profile.ok ? "" : " (" + s.profile.message + ")");
  }
  fmt::print("outputs             {} {}{}\n", h5_path, json_path, s.has_flow ? " " + profile_path : "");
}

}  // namespace

void RegisterTrack(CLI::App& app, AppContext& context) {
  auto cli = std::make_shared<TrackCliOptions>();
  CLI::App* cmd = app.add_subcommand(
      "track",
      "detect and track beads in a video or image sequence; writes tracks, fields and the outlet flow rate (HDF5 + JSON summary)");
  cmd->add_option("video", cli->video,
                  "video file (anything OpenCV's FFmpeg backend reads), a directory of PNG/TIFF frames or a file pattern \"dir/*.tif\" "
                  "(default: [video] frames of the config)");
  cmd->add_option("-c,--config", cli->config, "track.toml: [video] fps, [scale] mm_per_px, [detect] look/diameter_px, [[population]] name/diameter_px/look, [link], [outlet], [profile] band_mm/bin_mm (outlet profile), [fields]; docs/video.md")
      ->required();
  cmd->add_option("-o,--out", cli->out, "output HDF5 file (default <video name>_tracks.h5); the JSON summary goes beside it");
  cmd->add_flag("--force", cli->force, "overwrite existing outputs");
  cmd->callback([cli, &context] { RunTrack(*cli, context); });
}

}  // namespace hopper::apps
