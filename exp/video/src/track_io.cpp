// Streaming HDF5 output of tracks, per-frame counts, flow rate and synthetic truth (layout in
// exp/video/track_io.hpp). Block appends keep a long video's memory bounded; core's
// H5Appendable grows one row per call, too slow for thousands of beads per frame.
#include "exp/video/track_io.hpp"

#include <fmt/format.h>

#include <algorithm>

#include "core/error.hpp"
#include "core/flow_result.hpp"
#include "core/h5.hpp"

namespace hopper::video {

ColumnAppender::ColumnAppender(hid_t file, const std::string& path, const std::string& unit, bool integer) : path_(path) {
  const auto slash = path.rfind('/');
  if (slash != std::string::npos && slash > 0) H5EnsureGroup(file, path.substr(0, slash));
  hsize_t dims[1] = {0}, maxdims[1] = {H5S_UNLIMITED}, chunk[1] = {8192};
  const hid_t space = H5Screate_simple(1, dims, maxdims);
  const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 1, chunk);
  H5Pset_deflate(dcpl, 1);
  dataset_ = H5Dcreate2(file, path.c_str(), integer ? H5T_STD_I64LE : H5T_IEEE_F64LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  H5Pclose(dcpl);
  H5Sclose(space);
  if (dataset_ < 0) throw InputError(fmt::format("cannot create HDF5 dataset {}", path));
  if (!unit.empty()) H5SetAttribute(file, path, "unit", unit);
}

ColumnAppender::~ColumnAppender() {
  if (dataset_ >= 0) H5Dclose(dataset_);
}

void ColumnAppender::Append(const std::vector<double>& values) { AppendRaw(values.data(), values.size(), H5T_NATIVE_DOUBLE); }
void ColumnAppender::Append(const std::vector<std::int64_t>& values) { AppendRaw(values.data(), values.size(), H5T_NATIVE_INT64); }

void ColumnAppender::AppendRaw(const void* data, hsize_t n, hid_t mem_type) {
  if (n == 0) return;
  hsize_t size[1] = {rows_ + n}, start[1] = {rows_}, count[1] = {n};
  if (H5Dset_extent(dataset_, size) < 0) throw InputError(fmt::format("cannot extend HDF5 dataset {}", path_));
  const hid_t file_space = H5Dget_space(dataset_);
  H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start, nullptr, count, nullptr);
  const hid_t mem_space = H5Screate_simple(1, count, nullptr);
  const herr_t status = H5Dwrite(dataset_, mem_type, mem_space, file_space, H5P_DEFAULT, data);
  H5Sclose(mem_space);
  H5Sclose(file_space);
  if (status < 0) throw InputError(fmt::format("cannot write HDF5 dataset {}", path_));
  rows_ += n;
}

TrackWriter::TrackWriter(hid_t file)
    : frame_(file, "/tracks/frame", "", true),
      time_(file, "/tracks/time_s", "s", false),
      id_(file, "/tracks/track_id", "", true),
      x_px_(file, "/tracks/x_px", "px", false),
      y_px_(file, "/tracks/y_px", "px", false),
      x_m_(file, "/tracks/x_m", "m", false),
      y_m_(file, "/tracks/y_m", "m", false),
      vx_(file, "/tracks/vx_m_s", "m/s", false),
      vy_(file, "/tracks/vy_m_s", "m/s", false),
      confidence_(file, "/tracks/confidence", "1", false),
      misfit_(file, "/tracks/misfit", "1", false),
      partial_(file, "/tracks/partial", "", true),
      population_(file, "/tracks/population", "", true),
      frames_frame_(file, "/frames/frame", "", true),
      frames_time_(file, "/frames/time_s", "s", false),
      frames_count_(file, "/frames/detections", "", true),
      frames_rejected_(file, "/frames/rejected_misfit", "", true) {}

void TrackWriter::Write(const TrackRows& rows) {
  const std::size_t n = rows.size();
  frame_.Append(std::vector<std::int64_t>(n, rows.frame));
  time_.Append(std::vector<double>(n, rows.time_s));
  id_.Append(rows.track_id);
  x_px_.Append(rows.x_px);
  y_px_.Append(rows.y_px);
  x_m_.Append(rows.x_m);
  y_m_.Append(rows.y_m);
  vx_.Append(rows.vx_m_s);
  vy_.Append(rows.vy_m_s);
  confidence_.Append(rows.confidence);
  misfit_.Append(rows.misfit);
  partial_.Append(std::vector<std::int64_t>(rows.partial.begin(), rows.partial.end()));
  // Rows built by hand may leave the population column empty: population 0.
  std::vector<std::int64_t> population(n, 0);
  for (std::size_t i = 0; i < std::min(n, rows.population.size()); ++i) population[i] = rows.population[i];
  population_.Append(population);
  frames_frame_.Append(std::vector<std::int64_t>{rows.frame});
  frames_time_.Append(std::vector<double>{rows.time_s});
  frames_count_.Append(std::vector<std::int64_t>{static_cast<std::int64_t>(n)});
  frames_rejected_.Append(std::vector<std::int64_t>{rows.rejected_misfit});
}

void WriteFlowRate(hid_t file, const FlowRateResult& flow, const OutletLine& line) {
  H5EnsureGroup(file, "/flow_rate");
  H5WriteInts(file, "/flow_rate/crossings_per_frame", flow.counts_per_frame, {flow.counts_per_frame.size()}, "1");
  WriteFlowRateH5(file, "/flow_rate", flow.Block());  // the schema's block (docs/formats.md)
  H5SetAttribute(file, "/flow_rate", "crossings", static_cast<std::int64_t>(flow.crossings));
  H5SetAttribute(file, "/flow_rate", "duration_s", flow.duration_s);
  H5SetAttribute(file, "/flow_rate", "block_frames", static_cast<std::int64_t>(flow.block_frames));
  H5SetAttribute(file, "/flow_rate", "line_y_px", line.y_px);
  H5SetAttribute(file, "/flow_rate", "x0_px", line.x0_px);
  H5SetAttribute(file, "/flow_rate", "x1_px", line.x1_px);
}

TruthWriter::TruthWriter(hid_t file)
    : frame_(file, "/truth/frame", "", true),
      id_(file, "/truth/id", "", true),
      x_(file, "/truth/x_px", "px", false),
      y_(file, "/truth/y_px", "px", false),
      vx_(file, "/truth/vx_px_frame", "px/frame", false),
      vy_(file, "/truth/vy_px_frame", "px/frame", false) {}

void TruthWriter::Write(const TruthFrame& truth) {
  frame_.Append(std::vector<std::int64_t>(truth.size(), truth.frame));
  id_.Append(truth.id);
  x_.Append(truth.x_px);
  y_.Append(truth.y_px);
  vx_.Append(truth.vx_px_frame);
  vy_.Append(truth.vy_px_frame);
}

}  // namespace hopper::video
