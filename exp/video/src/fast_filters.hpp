// Per-pixel stages of bead detection written as few passes over the frame (internal to
// exp/video; used by locate.cpp). Each gives the same values as the chain of OpenCV calls it
// replaces (tests/exp/video/fast_filters_test.cpp compares them pixel by pixel):
//
//   NormaliseBackLit   N = -ln(max(I / max(B, 1e-6), 1e-3)), and round(4096 N) as 16-bit
//                      (cv::divide, cv::max, cv::log, *= -1, convertTo(CV_16S, 4096))
//   BoxBlurTwice16     two k x k box means of a 16-bit image, each rounded to the nearest
//                      integer, BORDER_REFLECT, scaled by `scale` into float
//                      (cv::blur twice on CV_16S, convertTo(CV_32F, scale)); exact integer sums
//   LocalPeaks         255 where v >= min_signal and v >= its 8 neighbours (neighbours outside
//                      the frame ignored), else 0 (cv::dilate 3x3 BORDER_REPLICATE, two
//                      cv::compare, cv::bitwise_and)
//
// Units: I, B in [0, 1] (grey / full scale); N optical density (dimensionless).
//
//   cv::Mat n, fixed, filtered, peaks;
//   NormaliseBackLit(image, envelope, &n, &fixed);
//   BoxBlurTwice16(fixed, 5, 1.0f / 4096.0f, &filtered);
//   LocalPeaks(filtered, 0.3f, &peaks);
#pragma once

#include <opencv2/core.hpp>

#include <vector>

namespace hopper::video::detail {

// image, envelope: CV_32FC1 of one size (the envelope may be a view into a larger matrix).
// normalised: CV_32FC1 N; fixed: CV_16SC1 round(4096 N), saturated.
void NormaliseBackLit(const cv::Mat& image, const cv::Mat& envelope, cv::Mat* normalised, cv::Mat* fixed);

// src: CV_16SC1; k odd >= 1; dst: CV_32FC1 = scale * box(box(src)).
void BoxBlurTwice16(const cv::Mat& src, int k, float scale, cv::Mat* dst);

// values: CV_32FC1; peaks: CV_8UC1.
void LocalPeaks(const cv::Mat& values, float min_signal, cv::Mat* peaks);

}  // namespace hopper::video::detail
