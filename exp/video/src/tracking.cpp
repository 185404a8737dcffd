// The streamed video job and its configuration (see exp/video/tracking.hpp).
#include "exp/video/tracking.hpp"

#include <fmt/format.h>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include <omp.h>

#include <algorithm>
#include <array>
#include <exception>
#include <chrono>
#include <cmath>
#include <filesystem>

#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/h5.hpp"
#include "core/log.hpp"
#include "core/units.hpp"
#include "exp/video/track_io.hpp"

namespace hopper::video {

namespace {

// [detect] mask_keep = "keep.png" (nonzero = use the pixel) or mask_exclude = "exclude.png"
// (nonzero = ignore it), relative to the configuration file; the result is LocateOptions::mask
// (0 = ignore). A mask that keeps less than 2 % of the frame is an error (the other convention?),
// and so is a mask that is one of the frames of an image-folder input.
void ReadMask(const ConfigFile& config, const ConfigTable& detect, const FrameSource& source, cv::Mat* mask) {
  namespace fs = std::filesystem;
  if (detect.Has("mask"))
    throw InputError(fmt::format("{}: detect.mask does not say its convention: give mask_keep = \"{}\" (nonzero pixels are searched) or "
                                 "mask_exclude = \"{}\" (nonzero pixels are ignored)",
                                 detect.Where("mask"), detect.String("mask"), detect.String("mask")));
  if (detect.Has("mask_keep") && detect.Has("mask_exclude"))
    throw InputError(fmt::format("{}: give one of detect.mask_keep or detect.mask_exclude, not both", detect.Where("mask_exclude")));
  const std::string key = detect.Has("mask_keep") ? "mask_keep" : "mask_exclude";
  if (!detect.Has(key)) return;
  const std::string name = detect.String(key);
  fs::path path = name;
  if (path.is_relative()) path = fs::path(config.path()).parent_path() / path;
  std::error_code ec;
  for (const std::string& frame : source.files())
    if (fs::equivalent(frame, path, ec))
      throw InputError(fmt::format("{}: detect.{} = \"{}\" is one of the frames of {}: give the frames as a file pattern, e.g. [video] "
                                   "frames = \"{}/*.tif\", that leaves the mask out",
                                   detect.Where(key), key, name, source.path(), fs::path(frame).parent_path().string()));
  const cv::Mat image = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
  if (image.empty())
    throw InputError(fmt::format("{}: detect.{} = \"{}\": cannot read the image {}", detect.Where(key), key, name, path.string()));
  if (image.size() != source.size())
    throw InputError(fmt::format("{}: detect.{} is {}x{} px but the frames are {}x{} px", detect.Where(key), key, image.cols, image.rows,
                                 source.size().width, source.size().height));
  cv::compare(image, 0, *mask, key == "mask_keep" ? cv::CMP_NE : cv::CMP_EQ);
  const double kept = static_cast<double>(cv::countNonZero(*mask)) / static_cast<double>(mask->total());
  if (kept < 0.02)
    throw InputError(fmt::format("{}: detect.{} = \"{}\" keeps {:.2f} % of the frame ({} px): nearly nothing would be searched; is it "
                                 "a {} (nonzero = {})?",
                                 detect.Where(key), key, name, 100.0 * kept, cv::countNonZero(*mask),
                                 key == "mask_keep" ? "mask_exclude" : "mask_keep", key == "mask_keep" ? "ignored" : "searched"));
}

// [[population]] tables: name, diameter_px (required), look = "opaque" | "glass", diameter_mm
// (default diameter_px x scale; checked against it within 25 %), min_signal, ring_transmission,
// centre_transmission, centre_fraction (glass). Empty without tables.
std::vector<Population> ReadPopulations(const ConfigTable& root, const ConfigTable& detect) {
  std::vector<Population> out;
  const std::vector<ConfigTable> tables = root.TableArray("population");
  if (tables.empty()) return out;
  if (detect.Has("diameter_px"))
    throw InputError(fmt::format("{}: detect.diameter_px and [[population]] tables: give each population's diameter_px in its table",
                                 detect.Where("diameter_px")));
  for (const ConfigTable& t : tables) {
    Population p;
    p.name = t.String("name");
    p.diameter_px = t.Double("diameter_px");
    t.Check("diameter_px", p.diameter_px >= 3 && p.diameter_px <= 200, "3 <= diameter_px <= 200");
    ParseBeadLook(t.Choice("look", "opaque", {"opaque", "glass"}), &p.look);
    p.min_signal = t.Double("min_signal", 0.0);
    t.Check("min_signal", p.min_signal >= 0 && p.min_signal < 5, "0 <= min_signal < 5 (0: default 0.3)");
    p.ring_transmission = t.Double("ring_transmission", p.ring_transmission);
    p.centre_transmission = t.Double("centre_transmission", p.centre_transmission);
    t.Check("centre_transmission", p.ring_transmission >= 0 && p.ring_transmission < p.centre_transmission && p.centre_transmission <= 1,
            "0 <= ring_transmission < centre_transmission <= 1");
    p.centre_fraction = t.Double("centre_fraction", p.centre_fraction);
    t.Check("centre_fraction", p.centre_fraction > 0 && p.centre_fraction < 1, "0 < centre_fraction < 1");
    if (p.look == BeadLook::kOpaque)
      for (const char* key : {"ring_transmission", "centre_transmission", "centre_fraction"})
        if (t.Has(key)) throw InputError(fmt::format("{}: {} is a key of look = \"glass\" populations", t.Where(key), t.Name(key)));
    t.Check("name", !p.name.empty() && p.name.find_first_of("/ ,") == std::string::npos, "a non-empty name without '/', ',' or spaces");
    for (const Population& q : out)
      if (q.name == p.name) throw InputError(fmt::format("{}: two populations are named \"{}\"", t.Where("name"), p.name));
    p.diameter_m = t.Has("diameter_mm") ? MmToM(t.Double("diameter_mm")) : 0.0;  // checked with the scale
    t.Check("diameter_mm", !t.Has("diameter_mm") || (p.diameter_m > 0 && p.diameter_m < 0.1), "0 < diameter_mm < 100");
    out.push_back(p);
  }
  return out;
}

// With populations: each population's diameter_mm (when given) must agree with its diameter_px at
// the scale within 25 %; diameter_m defaults to diameter_px x scale.
void CheckPopulationScale(const ConfigTable& root, double m_per_px, std::vector<Population>* pops) {
  const std::vector<ConfigTable> tables = root.TableArray("population");
  for (std::size_t i = 0; i < pops->size(); ++i) {
    Population& p = (*pops)[i];
    const double from_scale = p.diameter_px * m_per_px;
    if (p.diameter_m > 0 && std::abs(from_scale / p.diameter_m - 1.0) > 0.25)
      throw InputError(fmt::format("{}: the scale makes no sense for population \"{}\": diameter_px = {} px at {:.5g} mm/px is {:.4g} mm, but "
                                   "diameter_mm = {} (expected within 25 %)",
                                   tables[i].Where("diameter_mm"), p.name, p.diameter_px, m_per_px * 1e3, from_scale * 1e3, p.diameter_m * 1e3));
    if (!(p.diameter_m > 0)) p.diameter_m = from_scale;
  }
}

// The readers of ReadTrackOptions, one per table, called in the order of the file's sections
// (an error names the first bad key of that order). Each fills its part of *options.

// [video]: fps (or the container's), first_frame, max_frames, frames, width_px / height_px (checked
// against the frames of `source`).
void ReadVideoTable(const ConfigFile& config, const ConfigTable& root, const FrameSource& source, TrackOptions* options) {
  TrackOptions& o = *options;
  const cv::Size size = source.size();
  const ConfigTable video = root.Table("video");
  if (video.Has("fps")) {
    o.scale.fps = video.Double("fps");
    video.Check("fps", o.scale.fps > 0 && o.scale.fps < 1e7, "0 < fps < 1e7");
  } else {
    o.scale.fps = source.container_fps();
    if (!(o.scale.fps > 0))
      throw InputError(fmt::format("{}: [video] fps is required: {} stores no frame rate", config.path(), source.path()));
  }
  o.first_frame = video.Int("first_frame", 0);
  video.Check("first_frame", o.first_frame >= 0, "first_frame >= 0");
  o.max_frames = video.Int("max_frames", 0);
  video.Check("max_frames", o.max_frames >= 0, "max_frames >= 0 (0: all)");
  video.String("frames", "");  // the input when the command line gives none (VideoFromConfig)
  for (const char* key : {"width_px", "height_px"}) {
    if (!video.Has(key)) continue;
    const std::int64_t expected = video.Int(key);
    const int actual = std::string(key) == "width_px" ? size.width : size.height;
    if (expected != actual)
      throw InputError(fmt::format("{}: [video] {} = {} but the frames of {} are {}x{} px (another camera setting or another "
                                   "video than the configuration was written for?)",
                                   video.Where(key), key, expected, source.path(), size.width, size.height));
  }
}

// [detect] and the [[population]] tables: LocateOptions, the mask included.
void ReadDetectTable(const ConfigFile& config, const ConfigTable& root, const FrameSource& source, TrackOptions* options) {
  TrackOptions& o = *options;
  const cv::Size size = source.size();
  const ConfigTable detect = root.Table("detect");
  Look look = Look::kBackLit;
  ParseLook(detect.Choice("look", "backlit", {"backlit", "frontlit"}), &look);
  o.locate.look = look;
  o.locate.populations = ReadPopulations(root, detect);
  if (!o.locate.populations.empty() && look != Look::kBackLit)
    throw InputError(fmt::format("{}: [[population]] tables need detect.look = \"backlit\"", detect.Where("look")));
  if (o.locate.populations.empty() && detect.Has("diameter_px")) {
    std::vector<double> list;  // a list of diameters: several populations
    try {
      list = detect.DoubleArray("diameter_px");
    } catch (const InputError&) {
    }
    if (!list.empty())
      throw InputError(fmt::format("{}: detect.diameter_px = {} is a list: give one [[population]] table per bead size (name, diameter_px, "
                                   "look = \"opaque\" | \"glass\"; docs/video.md)",
                                   detect.Where("diameter_px"), detect.ValueText("diameter_px")));
  }
  double largest = 0.0;
  for (const Population& p : o.locate.populations) largest = std::max(largest, p.diameter_px);
  o.locate.diameter_px = o.locate.populations.empty() ? detect.Double("diameter_px") : largest;
  detect.Check("diameter_px", o.locate.diameter_px >= 3 && o.locate.diameter_px <= 200, "3 <= diameter_px <= 200");
  o.locate.min_signal = detect.Double("min_signal", 0.0);
  detect.Check("min_signal", o.locate.min_signal >= 0 && o.locate.min_signal < 1, "0 <= min_signal < 1 (0: default)");
  o.locate.min_separation_px = detect.Double("min_separation_px", 0.0);
  detect.Check("min_separation_px", o.locate.min_separation_px >= 0 && o.locate.min_separation_px <= 2 * o.locate.diameter_px,
               "0 <= min_separation_px <= 2 diameter_px");
  o.locate.edge_sigma_px = detect.Double("edge_sigma_px", o.locate.edge_sigma_px);
  detect.Check("edge_sigma_px", o.locate.edge_sigma_px > 0 && o.locate.edge_sigma_px < 0.25 * o.locate.diameter_px,
               "0 < edge_sigma_px < diameter_px / 4");
  o.locate.spot_sigma_px = detect.Double("spot_sigma_px", 0.0);
  detect.Check("spot_sigma_px", o.locate.spot_sigma_px >= 0 && o.locate.spot_sigma_px < 0.5 * o.locate.diameter_px,
               "0 <= spot_sigma_px < diameter_px / 2");
  o.locate.edge_margin_px = detect.Double("edge_margin_px", -1.0);
  o.locate.max_misfit = detect.Double("max_misfit", o.locate.max_misfit);
  detect.Check("max_misfit", o.locate.max_misfit >= 0 && o.locate.max_misfit <= 10, "0 <= max_misfit <= 10 (0: no goodness-of-fit cut)");
  o.locate.misfit_factor = detect.Double("misfit_factor", o.locate.misfit_factor);
  detect.Check("misfit_factor", o.locate.misfit_factor >= 1 && o.locate.misfit_factor <= 100, "1 <= misfit_factor <= 100");
  o.locate.min_visible = detect.Double("min_visible", o.locate.min_visible);
  detect.Check("min_visible", o.locate.min_visible > 0 && o.locate.min_visible <= 1, "0 < min_visible <= 1");
  const std::int64_t fit_sweeps = detect.Int("fit_sweeps", o.locate.fit_sweeps);
  detect.Check("fit_sweeps", fit_sweeps >= 1 && fit_sweeps <= 10,
               "1 <= fit_sweeps <= 10 (back-lit Gauss-Newton sweeps; 2: ~30 % smaller error on overlapping beads, ~40 % slower)");
  o.locate.fit_sweeps = static_cast<int>(fit_sweeps);
  if (detect.Has("roi_px")) {
    const std::vector<double> roi = detect.DoubleArray("roi_px");
    detect.Check("roi_px", roi.size() == 4 && roi[2] > 0 && roi[3] > 0 && roi[0] >= 0 && roi[1] >= 0 && roi[0] + roi[2] <= size.width &&
                               roi[1] + roi[3] <= size.height,
                 fmt::format("roi_px = [x, y, w, h] inside the {}x{} frame", size.width, size.height));
    o.locate.roi = cv::Rect(static_cast<int>(roi[0]), static_cast<int>(roi[1]), static_cast<int>(roi[2]), static_cast<int>(roi[3]));
  }
  ReadMask(config, detect, source, &o.locate.mask);
}

// [scale]: mm_per_px or points_px + distance_mm, bead_diameter_mm (checked against detect.diameter_px
// within 25 %; with populations each population's diameter_mm), origin_px. After [detect].
void ReadScaleTable(const ConfigFile& config, const ConfigTable& root, cv::Size size, TrackOptions* options) {
  TrackOptions& o = *options;
  const ConfigTable scale = root.Table("scale");
  o.bead_diameter_m = MmToM(scale.Double("bead_diameter_mm", 2.0));
  scale.Check("bead_diameter_mm", o.bead_diameter_m > 0 && o.bead_diameter_m < 0.1, "0 < bead_diameter_mm < 100");
  if (scale.Has("mm_per_px") == scale.Has("points_px"))
    throw InputError(fmt::format("{}: [scale] needs exactly one of mm_per_px or points_px (with distance_mm)", scale.Where("mm_per_px")));
  if (scale.Has("mm_per_px")) {
    const double mm = scale.Double("mm_per_px");
    scale.Check("mm_per_px", mm > 0 && mm < 1000, "0 < mm_per_px < 1000");
    o.scale.m_per_px = MmToM(mm);
  } else {
    const std::vector<double> p = scale.DoubleArray("points_px");
    scale.Check("points_px", p.size() == 4, "points_px = [x1, y1, x2, y2]");
    const double dist_px = std::hypot(p[2] - p[0], p[3] - p[1]);
    scale.Check("points_px", dist_px >= 10, "the two points at least 10 px apart");
    const double dist_mm = scale.Double("distance_mm");
    scale.Check("distance_mm", dist_mm > 0, "distance_mm > 0");
    o.scale.m_per_px = MmToM(dist_mm / dist_px);
  }
  const double bead_from_scale_m = o.locate.diameter_px * o.scale.m_per_px;
  CheckPopulationScale(root, o.scale.m_per_px, &o.locate.populations);
  if (!o.locate.populations.empty()) {
    if (scale.Has("bead_diameter_mm"))
      throw InputError(fmt::format("{}: with [[population]] tables give each population's diameter_mm in its table", scale.Where("bead_diameter_mm")));
    // The largest population's diameter: the outlet profile's band and bins.
    for (const Population& p : o.locate.populations)
      if (p.diameter_px == o.locate.diameter_px) o.bead_diameter_m = p.diameter_m;
  } else if (std::abs(bead_from_scale_m / o.bead_diameter_m - 1.0) > 0.25)
    throw InputError(fmt::format("{}: the scale makes no sense: detect.diameter_px = {} px at {:.5g} mm/px is a bead of {:.4g} mm, "
                                 "but scale.bead_diameter_mm = {} (expected within 25 %)",
                                 config.path(), o.locate.diameter_px, o.scale.m_per_px * 1e3, bead_from_scale_m * 1e3,
                                 o.bead_diameter_m * 1e3));
  const std::vector<double> origin = scale.DoubleArray("origin_px", {0.0, static_cast<double>(size.height - 1)});
  scale.Check("origin_px", origin.size() == 2, "origin_px = [x, y]");
  o.scale.origin_x_px = origin[0];
  o.scale.origin_y_px = origin[1];
}

// [link]: the linker's options, its defaults in bead diameters; the bounds where tracks end.
void ReadLinkTable(const ConfigTable& root, cv::Size size, TrackOptions* options) {
  TrackOptions& o = *options;
  const ConfigTable link = root.Table("link");
  o.link.search_radius_px = link.Double("search_radius_px", 0.5 * o.locate.diameter_px);
  link.Check("search_radius_px", o.link.search_radius_px > 0 && o.link.search_radius_px <= 5 * o.locate.diameter_px,
             "0 < search_radius_px <= 5 diameter_px");
  o.link.memory_frames = static_cast<int>(link.Int("memory_frames", 2));
  link.Check("memory_frames", o.link.memory_frames >= 0 && o.link.memory_frames <= 100, "0 <= memory_frames <= 100");
  const std::vector<double> prior = link.DoubleArray("prior_velocity_px_frame", {0.0, 0.0});
  link.Check("prior_velocity_px_frame", prior.size() == 2, "prior_velocity_px_frame = [vx, vy]");
  o.link.prior_vx_px_frame = prior[0];
  o.link.prior_vy_px_frame = prior[1];
  o.link.neighbour_velocity_radius_px = link.Double("neighbour_velocity_radius_px", 3.0 * o.locate.diameter_px);
  link.Check("neighbour_velocity_radius_px", o.link.neighbour_velocity_radius_px >= 0, "neighbour_velocity_radius_px >= 0");
  o.link.search = link.Choice("search", "grid", {"grid", "brute"}) == "grid" ? CandidateSearch::kGrid : CandidateSearch::kBruteForce;
  // Tracks end at once when their prediction leaves the frame, or the ROI when one is given.
  // Back-lit beads cut by the frame border may have their centre up to d/2 outside it.
  const double outside = o.locate.look == Look::kBackLit && o.locate.deblend && o.locate.edge_margin_px < 0 ? 0.5 * o.locate.diameter_px : 0.0;
  o.link.bounds_px = o.locate.roi.area() > 0 ? cv::Rect2d(o.locate.roi.x, o.locate.roi.y, o.locate.roi.width - 1, o.locate.roi.height - 1)
                                             : cv::Rect2d(-outside, -outside, size.width - 1 + 2 * outside, size.height - 1 + 2 * outside);
}

// [outlet] (the counting line) and [profile] (the outlet profile, which needs the line).
void ReadOutletTable(const ConfigTable& root, cv::Size size, TrackOptions* options) {
  TrackOptions& o = *options;
  if (root.HasTable("outlet")) {
    const ConfigTable outlet = root.Table("outlet");
    o.has_outlet = true;
    o.outlet.y_px = outlet.Double("y_px");
    outlet.Check("y_px", o.outlet.y_px > 0 && o.outlet.y_px < size.height - 1, fmt::format("0 < y_px < {}", size.height - 1));
    o.outlet.x0_px = outlet.Double("x0_px", 0.0);
    o.outlet.x1_px = outlet.Double("x1_px", size.width - 1.0);
    outlet.Check("x1_px", o.outlet.x1_px > o.outlet.x0_px, "x1_px > x0_px");
    o.profile = ReadOutletProfileOptions(root, o.scale, o.outlet, o.bead_diameter_m);
  } else if (root.HasTable("profile")) {
    throw InputError(fmt::format("{}: [profile] needs an [outlet] table (the line the profile is measured on)", root.Table("profile").Where("band_mm")));
  }
}

// [fields]: the cg grid over the frame in the physical frame (x right, y up), kernel and blocks.
void ReadFieldsTable(const ConfigTable& root, cv::Size size, TrackOptions* options) {
  TrackOptions& o = *options;
  if (root.HasTable("fields")) {
    const ConfigTable fields = root.Table("fields");
    o.has_fields = true;
    const double cell_m = MmToM(fields.Double("cell_mm", 2.0));
    fields.Check("cell_mm", cell_m > 0, "cell_mm > 0");
    cg::KernelType kernel = cg::KernelType::kLucy;
    cg::ParseKernelType(fields.Choice("kernel", "lucy", {"lucy", "gauss"}), &kernel);
    o.fields.kernel = kernel;
    o.fields.width_m = MmToM(fields.Double("width_mm", 4.0));
    o.fields.block_snapshots = static_cast<int>(fields.Int("block_frames", 50));
    fields.Check("block_frames", o.fields.block_snapshots >= 1, "block_frames >= 1");
    // The grid covers the frame in the physical frame (x right, y up).
    const double x_lo = o.scale.XToM(-0.5), x_hi = o.scale.XToM(size.width - 0.5);
    const double y_lo = o.scale.YToM(size.height - 0.5), y_hi = o.scale.YToM(-0.5);
    o.fields.grid.x0_m = x_lo;
    o.fields.grid.y0_m = y_lo;
    o.fields.grid.dx_m = o.fields.grid.dy_m = cell_m;
    o.fields.grid.nx = std::max(1, static_cast<int>((x_hi - x_lo) / cell_m));
    o.fields.grid.ny = std::max(1, static_cast<int>((y_hi - y_lo) / cell_m));
    std::string why;
    if (!o.fields.Validate(&why)) throw InputError(fmt::format("{}: {}", fields.Where("cell_mm"), why));
  }
}

}  // namespace

std::string VideoFromConfig(const ConfigFile& config) {
  const ConfigTable video = config.Root().Table("video");
  if (!video.Has("frames")) return "";
  std::filesystem::path path = video.String("frames");
  if (path.is_relative()) path = std::filesystem::path(config.path()).parent_path() / path;
  return path.string();
}

TrackOptions ReadTrackOptions(const ConfigFile& config, const FrameSource& source) {
  TrackOptions o;
  o.config_text = config.text();
  o.config_path = config.path();
  const ConfigTable root = config.Root();
  const cv::Size size = source.size();
  ReadVideoTable(config, root, source, &o);
  ReadDetectTable(config, root, source, &o);
  ReadScaleTable(config, root, size, &o);
  ReadLinkTable(root, size, &o);
  ReadOutletTable(root, size, &o);
  ReadFieldsTable(root, size, &o);
  config.RejectUnknownKeys();
  return o;
}

namespace {

// The first frame must show beads of the configured size: no bead, or many more candidates
// rejected by the bead model than accepted, is an error that gives the sizes the frame shows.
void CheckFirstFrame(const cv::Mat& frame, const Detections& d, const LocateOptions& locate, const std::string& where) {
  const std::int64_t found = static_cast<std::int64_t>(d.size());
  if (found > 0 && !(d.rejected_misfit >= 20 && d.rejected_misfit > 2 * found)) return;
  std::vector<double> sizes = BlobDiameters(frame, locate.look);
  std::string seen = fmt::format("the frame shows no {} blob", locate.look == Look::kBackLit ? "dark" : "bright");
  if (!sizes.empty()) {
    std::sort(sizes.begin(), sizes.end());
    auto at = [&](double q) { return sizes[static_cast<std::size_t>(q * (sizes.size() - 1))]; };
    seen = fmt::format("the {} blobs of this frame are {:.1f} px across (median of {}; 10-90 %: {:.1f}-{:.1f} px)",
                       locate.look == Look::kBackLit ? "dark" : "bright", at(0.5), sizes.size(), at(0.1), at(0.9));
  }
  throw InputError(fmt::format("{}: the bead size matches nothing: {} beads of detect.diameter_px = {} px ({}) found, {} candidates "
                               "rejected by the bead model; {}. Check detect.diameter_px, look and min_signal",
                               where, found, locate.diameter_px, ToString(locate.look), d.rejected_misfit, seen));
}

// /populations/<name>: attributes index, look, diameter_px, diameter_m, detections, tracks,
// partial_detections; with an [outlet] the flow-rate block of the population (as /flow_rate);
// with [fields] its fields (cg layout) under /populations/<name>/fields.
void WritePopulations(hid_t file, const TrackOptions& options, const std::vector<std::unique_ptr<OutletCounter>>& counters,
                      const std::vector<std::unique_ptr<cg::TimeAveragedFields>>& fields, const PopulationLinker& linker,
                      TrackSummary* summary) {
  const std::vector<Population>& pops = options.locate.populations;
  if (pops.empty()) return;
  std::string names;
  for (const Population& p : pops) names += (names.empty() ? "" : ",") + p.name;
  H5SetAttribute(file, "/tracks/population", "names", names);
  for (std::size_t i = 0; i < pops.size(); ++i) {
    PopulationSummary& s = summary->populations[i];
    s.tracks = linker.stats(i).tracks_started;
    const std::string group = "/populations/" + pops[i].name;
    H5EnsureGroup(file, group);
    H5SetAttribute(file, group, "index", static_cast<std::int64_t>(i));
    H5SetAttribute(file, group, "look", std::string(ToString(pops[i].look)));
    H5SetAttribute(file, group, "diameter_px", pops[i].diameter_px);
    H5SetAttribute(file, group, "diameter_m", pops[i].diameter_m);
    H5SetAttribute(file, group, "detections", s.detections);
    H5SetAttribute(file, group, "tracks", s.tracks);
    H5SetAttribute(file, group, "partial_detections", s.partial_detections);
    if (options.has_outlet) {
      s.flow = counters[i]->Result();
      H5EnsureGroup(file, group + "/flow_rate");
      WriteFlowRateH5(file, group + "/flow_rate", s.flow.Block());
      H5SetAttribute(file, group + "/flow_rate", "crossings", static_cast<std::int64_t>(s.flow.crossings));
    }
    if (!fields.empty()) cg::WriteFields(file, group + "/fields", fields[i]->Result());
  }
}

}  // namespace

namespace {

// The serial stages after detection, fed with the located frames in frame order: the linker (one
// per population), the velocity stage, the outlet counters, the fields, the outlet profile and the
// track writer, and the summary they add up.
struct SerialStages {
  SerialStages(hid_t file, const TrackOptions& track_options)
      : options(track_options),
        pops(track_options.locate.populations),
        writer(file),
        linker(track_options.link, std::max<std::size_t>(1, pops.size())),
        velocities(track_options.scale, track_options.link.memory_frames),
        counter(track_options.outlet, track_options.scale.fps, track_options.link.memory_frames) {
    if (options.has_fields) fields = std::make_unique<cg::TimeAveragedFields>(options.fields);
    // Per population: outlet counter and fields; the fields of all beads use each one's diameter.
    for (const Population& p : pops) {
      pop_counters.push_back(std::make_unique<OutletCounter>(options.outlet, options.scale.fps, options.link.memory_frames));
      if (options.has_fields) pop_fields.push_back(std::make_unique<cg::TimeAveragedFields>(options.fields));
      pop_diameters_m.push_back(p.diameter_m);
    }
    if (options.has_outlet) profile = std::make_unique<OutletProfileAccumulator>(options.profile);
    for (const Population& p : pops) {
      PopulationSummary ps;
      ps.name = p.name;
      summary.populations.push_back(ps);
    }
  }

  // Frames whose velocities are complete: written, added to the fields and the outlet profile.
  void Consume(const std::vector<TrackRows>& done) {
    for (const TrackRows& rows : done) {
      writer.Write(rows);
      if (fields && pops.empty()) AddToFields(rows, options.bead_diameter_m, fields.get());
      if (fields && !pops.empty()) AddPopulationsToFields(rows, pop_diameters_m, -1, fields.get());
      for (std::size_t p = 0; p < pop_fields.size(); ++p) AddPopulationsToFields(rows, pop_diameters_m, static_cast<int>(p), pop_fields[p].get());
      if (profile) profile->Push(rows);
    }
  }

  // One located frame f: linked, counted at the outlet, its velocities and counts taken.
  void Push(Detections& d, std::int64_t f) {
    d.frame = f;
    d.time_s = f / options.scale.fps;
    const Detections linked = linker.Push(d);
    if (options.has_outlet) counter.Push(linked);
    if (options.has_outlet)
      for (std::size_t p = 0; p < pops.size(); ++p) pop_counters[p]->Push(OfPopulation(linked, static_cast<std::uint8_t>(p)));
    if (!pops.empty()) {
      for (std::size_t i = 0; i < d.size(); ++i) {
        ++summary.populations[d.population[i]].detections;
        summary.populations[d.population[i]].partial_detections += d.partial[i];
      }
    }
    Consume(velocities.Push(linked));
    summary.detections += static_cast<std::int64_t>(d.size());
    summary.rejected_misfit += d.rejected_misfit;
    for (const std::uint8_t p : d.partial) summary.partial_detections += p;
    ++summary.frames;
  }

  // After the last frame: the summary, the flow rate, the outlet profile, the fields, the
  // populations and the root attributes written to `file`.
  void Finish(hid_t file, double seconds) {
    summary.link_stats = linker.stats();
    summary.tracks = summary.link_stats.tracks_started;
    summary.links = summary.link_stats.links;
    summary.beads_per_frame = static_cast<double>(summary.detections) / summary.frames;
    summary.mean_track_length = summary.tracks > 0 ? static_cast<double>(summary.detections) / summary.tracks : 0.0;
    summary.frames_per_s = seconds > 0 ? summary.frames / seconds : 0.0;
    if (options.has_outlet) {
      summary.has_flow = true;
      summary.flow = counter.Result();
      WriteFlowRate(file, summary.flow, options.outlet);
      summary.profile = profile->Result();
      WriteOutletProfileH5(file, "/outlet_profile", summary.profile);
    }
    if (fields) cg::WriteFields(file, "/fields", fields->Result());
    WritePopulations(file, options, pop_counters, pop_fields, linker, &summary);
    H5SetAttribute(file, "/", "frames", summary.frames);
    H5SetAttribute(file, "/", "tracks", summary.tracks);
    H5SetAttribute(file, "/", "beads_per_frame", summary.beads_per_frame);
    H5SetAttribute(file, "/", "rejected_misfit", summary.rejected_misfit);
    H5SetAttribute(file, "/", "partial_detections", summary.partial_detections);
    H5SetAttribute(file, "/", "max_misfit", options.locate.max_misfit);
    H5SetAttribute(file, "/", "fps", options.scale.fps);
    H5SetAttribute(file, "/", "mm_per_px", options.scale.m_per_px * 1e3);
    H5SetAttribute(file, "/", "diameter_px", options.locate.diameter_px);
    H5SetAttribute(file, "/", "look", std::string(ToString(options.locate.look)));
  }

  const TrackOptions& options;
  const std::vector<Population>& pops;
  TrackWriter writer;
  PopulationLinker linker;  // one linker per population (a track never changes population); one without
  VelocityStage velocities;
  OutletCounter counter;
  std::unique_ptr<cg::TimeAveragedFields> fields;
  std::vector<std::unique_ptr<OutletCounter>> pop_counters;
  std::vector<std::unique_ptr<cg::TimeAveragedFields>> pop_fields;
  std::vector<double> pop_diameters_m;
  std::unique_ptr<OutletProfileAccumulator> profile;
  TrackSummary summary;
};

// A batch of frames on its way through the pipeline: decoded, located (or the error of its
// detection), linked.
struct FrameBatch {
  std::vector<cv::Mat> frames;
  std::vector<Detections> located;
  std::vector<std::int64_t> index;
  std::vector<std::string> errors;
  int filled = 0;
};

// Frames are decoded in order into batches of 2 x threads frames, located in parallel (one
// workspace per thread) and then linked in order: memory is bounded by three batches, not the
// video length. The serial work overlaps the parallel one: while the threads locate batch k,
// one of them first links (and writes) batch k - 1 and decodes batch k + 1, then joins the
// others on batch k (OpenMP dynamic schedule). Frames, not pixels, are the unit of
// parallelism, so OpenCV's own threads are switched off meanwhile.
class FramePipeline {
 public:
  FramePipeline(FrameSource& source, const TrackOptions& options, SerialStages* stages, const std::function<void(std::int64_t)>& progress)
      : source_(source), options_(options), stages_(*stages), progress_(progress), threads_(std::max(1, omp_get_max_threads())),
        batch_size_(2 * threads_), workspaces_(threads_) {
    for (FrameBatch& b : batches_) {
      b.frames.resize(batch_size_);
      b.located.resize(batch_size_);
      b.index.resize(batch_size_);
      b.errors.resize(batch_size_);
    }
  }

  void Run() {
    const int opencv_threads = cv::getNumThreads();
    cv::setNumThreads(0);
    struct RestoreThreads {
      int n;
      ~RestoreThreads() { cv::setNumThreads(n); }
    } restore{opencv_threads};
    // batches_[(i + 2) % 3]: located, to be linked; batches_[i % 3]: to be located; batches_[(i + 1) % 3]: to be decoded.
    Fill(batches_[0]);
    for (std::int64_t i = 0; batches_[i % 3].filled > 0 || batches_[(i + 2) % 3].filled > 0; ++i) {
      FrameBatch& now = batches_[i % 3];
      FrameBatch& next = batches_[(i + 1) % 3];
      FrameBatch& done = batches_[(i + 2) % 3];
      std::exception_ptr serial_error;
#pragma omp parallel num_threads(threads_)
      {
#pragma omp single nowait
        {
          try {
            Link(done);
            Fill(next);
          } catch (...) {
            serial_error = std::current_exception();
          }
        }
#pragma omp for schedule(dynamic, 1)
        for (int k = 0; k < now.filled; ++k) {
          try {
            now.located[k] = Locate(now.frames[k], options_.locate, &workspaces_[omp_get_thread_num()]);
          } catch (const std::exception& e) {
            now.errors[k] = e.what();
          }
        }
      }
      if (serial_error) std::rethrow_exception(serial_error);
    }
  }

 private:
  // Decodes the next frames of the source (from first_frame, at most max_frames in all) into b.
  void Fill(FrameBatch& b) {
    b.filled = 0;
    while (more_ && b.filled < batch_size_) {
      if (options_.max_frames > 0 && taken_ >= options_.max_frames) {
        more_ = false;
        break;
      }
      if (!source_.Read(&b.frames[b.filled])) {
        more_ = false;
        break;
      }
      const std::int64_t f = index_++;
      if (f < options_.first_frame) continue;
      b.frames[b.filled] = b.frames[b.filled].clone();  // the decoder may reuse its buffer
      b.errors[b.filled].clear();
      b.index[b.filled++] = f;
      ++taken_;
    }
  }

  // Passes the located frames of b, in order, to the serial stages (the first one checked).
  void Link(FrameBatch& b) {
    for (int k = 0; k < b.filled; ++k) {
      if (!b.errors[k].empty()) throw InputError(fmt::format("{} frame {}: {}", source_.path(), b.index[k], b.errors[k]));
      Detections& d = b.located[k];
      const std::int64_t f = b.index[k];
      if (stages_.summary.frames == 0) CheckFirstFrame(b.frames[k], d, options_.locate, fmt::format("{} frame {}", source_.path(), f));
      if (d.size() == 0) LogWarning("{} frame {}: no bead found (empty frame?)", source_.path(), f);
      stages_.Push(d, f);
      if (progress_) progress_(stages_.summary.frames);
    }
    b.filled = 0;
  }

  FrameSource& source_;
  const TrackOptions& options_;
  SerialStages& stages_;
  const std::function<void(std::int64_t)>& progress_;
  const int threads_, batch_size_;
  std::array<FrameBatch, 3> batches_;
  std::vector<LocateWorkspace> workspaces_;
  std::int64_t index_ = 0, taken_ = 0;
  bool more_ = true;
};

// No frame at all, or fewer than the container announces (a truncated or damaged file, whose
// numbers would be silently short, e.g. a flow rate from 2 frames): InputError, nothing written.
void CheckFramesTracked(const FrameSource& source, const TrackOptions& options, std::int64_t frames) {
  if (frames == 0)
    throw InputError(fmt::format("{}: no frame to process (first_frame = {}, the video has {} frames)", source.path(), options.first_frame,
                                 source.frames_read()));
  const std::int64_t announced = source.frame_count();
  if (announced > 0) {
    std::int64_t expected = announced - options.first_frame;
    if (options.max_frames > 0) expected = std::min(expected, options.max_frames);
    if (frames < expected)
      throw InputError(fmt::format("{}: the video ends after {} frames but its container announces {}: the file is truncated or damaged "
                                   "(nothing written); to track the {} frames that can be read, set [video] max_frames = {}",
                                   source.path(), source.frames_read(), announced, frames, frames));
  }
}

}  // namespace

TrackSummary RunTracking(FrameSource& source, const TrackOptions& options, const std::string& h5_path, const Provenance& provenance,
                         const std::function<void(std::int64_t)>& progress) {
  std::string why;
  if (!options.scale.Validate(&why)) throw InputError(why);
  if (!options.locate.Validate(&why)) throw InputError(why);
  H5File file = H5File::Create(h5_path);
  WriteProvenance(file.id(), provenance);
  SerialStages stages(file.id(), options);
  FramePipeline pipeline(source, options, &stages, progress);
  const auto start = std::chrono::steady_clock::now();
  pipeline.Run();
  stages.Consume(stages.velocities.Flush());
  CheckFramesTracked(source, options, stages.summary.frames);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stages.Finish(file.id(), seconds);
  return stages.summary;
}

}  // namespace hopper::video
