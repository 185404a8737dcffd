// Streaming frame input and output: video files through OpenCV's FFmpeg backend, or image
// sequences (a directory of PNG/TIFF files, 8 or 16 bit, read in name order, or the files of one
// folder matching a pattern, "dir/frame_*.tif": `*`, `?` and `[...]` in the file name). Frames come out
// one at a time as one-channel CV_8UC1 / CV_16UC1 (colour video is converted to grey), so a
// long video is never loaded whole.
//
//   hopper::video::FrameSource source("clip.mkv");   // InputError if it cannot be opened
//   cv::Mat frame;
//   while (source.Read(&frame)) { ... }
//
// FrameSink writes frames: "*.mkv" / "*.avi" with codec "ffv1" (lossless) or "mjpg" (lossy,
// the compression option of the renderer), or a directory of PNG files (frame_000000.png, 8 or
// 16 bit). 16-bit frames need the PNG sequence.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace hopper::video {

class FrameSource {
 public:
  explicit FrameSource(const std::string& path);
  // Next frame; false at the end. InputError if a frame cannot be decoded.
  bool Read(cv::Mat* frame);
  // Number of frames if known (image sequences, most containers), else -1.
  std::int64_t frame_count() const { return frame_count_; }
  // Frame rate stored in the container (0 if unknown or an image sequence).
  double container_fps() const { return fps_; }
  cv::Size size() const { return size_; }
  const std::string& path() const { return path_; }
  std::int64_t frames_read() const { return next_; }
  // The image files of a sequence (empty for a video file).
  const std::vector<std::string>& files() const { return files_; }

 private:
  std::string path_;
  bool sequence_ = false;
  std::vector<std::string> files_;
  cv::VideoCapture capture_;
  cv::Mat first_;  // the first frame, read at open time to validate the input
  bool first_pending_ = false;
  std::int64_t next_ = 0, frame_count_ = -1;
  double fps_ = 0.0;
  cv::Size size_;
};

class FrameSink {
 public:
  // codec: "ffv1", "mjpg" (video files) or "png" (path is a directory, created).
  FrameSink(const std::string& path, const std::string& codec, cv::Size size, double fps);
  void Write(const cv::Mat& frame);
  std::int64_t frames() const { return frames_; }
  void Close();

 private:
  std::string path_, codec_;
  cv::Size size_;
  cv::VideoWriter writer_;
  std::int64_t frames_ = 0;
};

}  // namespace hopper::video
