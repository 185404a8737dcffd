// Frame input (video through OpenCV/FFmpeg, image sequences) and output (FFV1/MJPG video, PNG
// sequences); see exp/video/frame_source.hpp.
#include "exp/video/frame_source.hpp"

#include <fmt/format.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <filesystem>

#include <fnmatch.h>
#include <tiffio.h>

#include "core/error.hpp"

namespace hopper::video {

namespace fs = std::filesystem;

namespace {

cv::Mat ToGrey(const cv::Mat& frame, const std::string& where) {
  if (frame.depth() != CV_8U && frame.depth() != CV_16U)
    throw InputError(fmt::format("{}: frame depth {} is not supported (expected 8 or 16 bit)", where, frame.depth()));
  if (frame.channels() == 1) return frame;
  cv::Mat grey;
  if (frame.channels() == 3)
    cv::cvtColor(frame, grey, cv::COLOR_BGR2GRAY);
  else if (frame.channels() == 4)
    cv::cvtColor(frame, grey, cv::COLOR_BGRA2GRAY);
  else
    throw InputError(fmt::format("{}: {} channels are not supported (expected grey or colour)", where, frame.channels()));
  return grey;
}

// A grey 8- or 16-bit TIFF (one sample per pixel, unsigned, black = 0, rows top to bottom, in
// strips) read row by row with libtiff. OpenCV reads every 8-bit TIFF through libtiff's RGBA
// interface and converts the colour back to grey, which cost more than locating the beads of a
// sparse frame; the values are the same (the grey of R = G = B = v is v). Returns false, with
// `frame` untouched, for any other layout (OpenCV reads it then).
bool ReadGreyTiff(const std::string& file, cv::Mat* frame) {
  TIFFSetWarningHandler(nullptr);
  TIFF* tif = TIFFOpen(file.c_str(), "r");
  if (!tif) return false;
  struct Close {
    TIFF* t;
    ~Close() { TIFFClose(t); }
  } close{tif};
  std::uint32_t width = 0, height = 0;
  std::uint16_t samples = 1, bits = 0, photometric = 0, format = SAMPLEFORMAT_UINT, planar = PLANARCONFIG_CONTIG,
                orientation = ORIENTATION_TOPLEFT;
  TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &height);
  TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(tif, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLEFORMAT, &format);
  TIFFGetFieldDefaulted(tif, TIFFTAG_PLANARCONFIG, &planar);
  TIFFGetFieldDefaulted(tif, TIFFTAG_ORIENTATION, &orientation);
  if (!TIFFGetField(tif, TIFFTAG_PHOTOMETRIC, &photometric)) return false;
  if (width == 0 || height == 0 || width > 1u << 16 || height > 1u << 16 || samples != 1 || (bits != 8 && bits != 16) ||
      format != SAMPLEFORMAT_UINT || planar != PLANARCONFIG_CONTIG || orientation != ORIENTATION_TOPLEFT ||
      photometric != PHOTOMETRIC_MINISBLACK || TIFFIsTiled(tif) || TIFFScanlineSize(tif) != static_cast<tmsize_t>(width * bits / 8))
    return false;
  cv::Mat out(static_cast<int>(height), static_cast<int>(width), bits == 8 ? CV_8UC1 : CV_16UC1);
  for (std::uint32_t y = 0; y < height; ++y)
    if (TIFFReadScanline(tif, out.ptr(static_cast<int>(y)), y, 0) < 0) return false;
  *frame = out;
  return true;
}

// One image of a sequence, grey, 8 or 16 bit.
cv::Mat ReadImage(const std::string& file) {
  std::string ext = fs::path(file).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  cv::Mat f;
  if ((ext == ".tif" || ext == ".tiff") && ReadGreyTiff(file, &f)) return f;
  return cv::imread(file, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE);
}

}  // namespace

FrameSource::FrameSource(const std::string& path) : path_(path) {
  std::error_code ec;
  const std::string name = fs::path(path).filename().string();
  if (name.find_first_of("*?[") != std::string::npos) {
    // A file pattern: the images of that folder whose name matches it, in name order.
    sequence_ = true;
    const fs::path dir = fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path();
    if (!fs::is_directory(dir, ec)) throw InputError(fmt::format("{}: no such folder {}", path, dir.string()));
    for (const auto& entry : fs::directory_iterator(dir))
      if (entry.is_regular_file() && fnmatch(name.c_str(), entry.path().filename().c_str(), 0) == 0) files_.push_back(entry.path().string());
    std::sort(files_.begin(), files_.end());
    if (files_.empty()) throw InputError(fmt::format("{}: the pattern matches no file in {}", path, dir.string()));
    frame_count_ = static_cast<std::int64_t>(files_.size());
    cv::Mat f = ReadImage(files_[0]);
    if (f.empty()) throw InputError(fmt::format("{}: cannot decode image (expected PNG or TIFF, 8 or 16 bit)", files_[0]));
    first_ = f;
  } else if (!fs::exists(path, ec)) {
    throw InputError(fmt::format("{}: no such video file or image directory", path));
  } else if (fs::is_directory(path, ec)) {
    sequence_ = true;
    for (const auto& entry : fs::directory_iterator(path)) {
      std::string ext = entry.path().extension().string();
      std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
      if (ext == ".png" || ext == ".tif" || ext == ".tiff") files_.push_back(entry.path().string());
    }
    std::sort(files_.begin(), files_.end());
    if (files_.empty()) throw InputError(fmt::format("{}: directory holds no .png/.tif/.tiff images", path));
    frame_count_ = static_cast<std::int64_t>(files_.size());
    cv::Mat f = ReadImage(files_[0]);
    if (f.empty()) throw InputError(fmt::format("{}: cannot decode image (expected PNG or TIFF, 8 or 16 bit)", files_[0]));
    first_ = f;
  } else {
    if (!capture_.open(path, cv::CAP_FFMPEG) || !capture_.isOpened())
      throw InputError(fmt::format("{}: cannot open as a video (OpenCV FFmpeg backend); give a video file or a directory of images", path));
    fps_ = capture_.get(cv::CAP_PROP_FPS);
    const double n = capture_.get(cv::CAP_PROP_FRAME_COUNT);
    frame_count_ = n > 0 ? static_cast<std::int64_t>(n) : -1;
    cv::Mat f;
    if (!capture_.read(f) || f.empty()) throw InputError(fmt::format("{}: the video holds no decodable frame", path));
    first_ = ToGrey(f, fmt::format("{} frame 0", path));
  }
  size_ = first_.size();
  first_pending_ = true;
}

bool FrameSource::Read(cv::Mat* frame) {
  if (first_pending_) {
    *frame = first_;
    first_pending_ = false;
    first_.release();
    ++next_;
    return true;
  }
  cv::Mat f;
  if (sequence_) {
    if (next_ >= static_cast<std::int64_t>(files_.size())) return false;
    const std::string& file = files_[next_];
    f = ReadImage(file);
    if (f.empty()) throw InputError(fmt::format("{}: cannot decode image (expected PNG or TIFF, 8 or 16 bit)", file));
    f = ToGrey(f, file);
  } else {
    if (!capture_.read(f) || f.empty()) return false;
    f = ToGrey(f, fmt::format("{} frame {}", path_, next_));
  }
  if (f.size() != size_)
    throw InputError(fmt::format("{} frame {}: size {}x{} differs from the first frame {}x{}", path_, next_, f.cols, f.rows,
                                 size_.width, size_.height));
  *frame = f;
  ++next_;
  return true;
}

FrameSink::FrameSink(const std::string& path, const std::string& codec, cv::Size size, double fps)
    : path_(path), codec_(codec), size_(size) {
  if (codec == "png") {
    fs::create_directories(path);
    return;
  }
  int fourcc = 0;
  if (codec == "ffv1")
    fourcc = cv::VideoWriter::fourcc('F', 'F', 'V', '1');
  else if (codec == "mjpg")
    fourcc = cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
  else
    throw InputError(fmt::format("video codec \"{}\" is not one of ffv1, mjpg, png", codec));
  if (!writer_.open(path, cv::CAP_FFMPEG, fourcc, fps, size, false) || !writer_.isOpened())
    throw InputError(fmt::format("{}: cannot open a {} video writer (OpenCV FFmpeg backend)", path, codec));
}

void FrameSink::Write(const cv::Mat& frame) {
  HOPPER_CHECK(frame.size() == size_ && frame.channels() == 1) << "frame size/channels";
  if (codec_ == "png") {
    const std::string file = fmt::format("{}/frame_{:06d}.png", path_, frames_);
    if (!cv::imwrite(file, frame)) throw InputError(fmt::format("{}: cannot write image", file));
  } else {
    if (frame.depth() != CV_8U) throw InputError(fmt::format("{}: {} video needs 8-bit frames; use the png sequence for 16 bit", path_, codec_));
    writer_.write(frame);
  }
  ++frames_;
}

void FrameSink::Close() {
  if (writer_.isOpened()) writer_.release();
}

}  // namespace hopper::video
