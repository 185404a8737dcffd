// The one-pass per-pixel stages of bead detection (exp/video/src/fast_filters.hpp) against the
// chains of OpenCV calls they replace, value for value: on random images (odd sizes, images
// smaller than the kernel, negative values) and on rendered back-lit frames.
#include "fast_filters.hpp"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <random>

#include "exp/video/synthetic.hpp"
#include "test_util.hpp"

namespace hopper::video::detail {
namespace {

// Largest |a - b| over the pixels (both of one type, converted to double).
double MaxDiff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat da, db;
  a.convertTo(da, CV_64F);
  b.convertTo(db, CV_64F);
  return cv::norm(da, db, cv::NORM_INF);
}

cv::Mat RandomFixed(cv::Size size, std::mt19937_64& rng) {
  cv::Mat m(size, CV_16S);
  std::uniform_int_distribution<int> u(-3000, 28000);
  for (int y = 0; y < m.rows; ++y)
    for (int x = 0; x < m.cols; ++x) m.at<std::int16_t>(y, x) = static_cast<std::int16_t>(u(rng));
  return m;
}

TEST(FastFilters, BoxBlurTwiceEqualsTwoOpenCvBlurs) {
  std::mt19937_64 rng(hopper::test::Seed());
  for (const cv::Size size : {cv::Size(1280, 40), cv::Size(301, 157), cv::Size(17, 9), cv::Size(3, 2), cv::Size(1, 1)})
    for (const int k : {1, 3, 5, 7, 9, 15}) {
      const cv::Mat src = RandomFixed(size, rng);
      cv::Mat a, b, ref, fast;
      cv::blur(src, a, cv::Size(k, k), cv::Point(-1, -1), cv::BORDER_REFLECT);
      cv::blur(a, b, cv::Size(k, k), cv::Point(-1, -1), cv::BORDER_REFLECT);
      b.convertTo(ref, CV_32F, 1.0 / 4096.0);
      BoxBlurTwice16(src, k, 1.0f / 4096.0f, &fast);
      EXPECT_EQ(MaxDiff(ref, fast), 0.0) << size << " k = " << k;
    }
}

TEST(FastFilters, LocalPeaksEqualsDilateAndCompare) {
  std::mt19937_64 rng(hopper::test::Seed());
  std::uniform_int_distribution<int> u(0, 6);  // few levels: many ties and plateaus
  for (const cv::Size size : {cv::Size(200, 120), cv::Size(31, 7), cv::Size(1, 5), cv::Size(6, 1), cv::Size(1, 1)}) {
    cv::Mat f(size, CV_32F);
    for (int y = 0; y < f.rows; ++y)
      for (int x = 0; x < f.cols; ++x) f.at<float>(y, x) = 0.1f * static_cast<float>(u(rng));
    for (const float min_signal : {0.0f, 0.3f}) {
      cv::Mat dilated, ref, above, fast;
      cv::dilate(f, dilated, cv::Mat(), cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
      cv::compare(f, dilated, ref, cv::CMP_GE);
      cv::compare(f, min_signal, above, cv::CMP_GE);
      cv::bitwise_and(ref, above, ref);
      LocalPeaks(f, min_signal, &fast);
      EXPECT_EQ(MaxDiff(ref, fast), 0.0) << size << " min_signal = " << min_signal;
      EXPECT_GT(cv::countNonZero(fast), 0) << size;
    }
  }
}

// The normalisation of a rendered back-lit frame (uneven illumination, noise) with its envelope
// replaced by a smooth field that also dips below the frame and to zero.
TEST(FastFilters, NormaliseBackLitEqualsOpenCvChain) {
  std::mt19937_64 rng(hopper::test::Seed());
  for (const cv::Size size : {cv::Size(256, 176), cv::Size(181, 61)}) {
    KinematicOptions k;
    k.width_px = size.width;
    k.height_px = size.height;
    k.diameter_px = 12;
    KinematicFlow flow(k, 1);
    RenderOptions r;
    const cv::Mat frame = Render(flow, 3.0, r, rng);
    cv::Mat image, envelope(size, CV_32F);
    frame.convertTo(image, CV_32F, 1.0 / 255.0);
    for (int y = 0; y < size.height; ++y)
      for (int x = 0; x < size.width; ++x)
        envelope.at<float>(y, x) = x < 3 ? 0.0f : 0.5f + 0.5f * static_cast<float>(x) / static_cast<float>(size.width);
    cv::Mat floored, ref, ref_fixed;
    cv::max(envelope, 1e-6, floored);
    cv::divide(image, floored, ref);
    cv::max(ref, 1e-3, ref);
    cv::log(ref, ref);
    ref *= -1.0;
    ref.convertTo(ref_fixed, CV_16S, 4096.0);
    cv::Mat n, fixed;
    NormaliseBackLit(image, envelope, &n, &fixed);
    EXPECT_EQ(MaxDiff(ref, n), 0.0) << size;
    EXPECT_EQ(MaxDiff(ref_fixed, fixed), 0.0) << size;
    double lo = 0, hi = 0;
    cv::minMaxLoc(n, &lo, &hi);
    EXPECT_LT(lo, 0.0);  // brighter than the envelope somewhere
    EXPECT_GT(hi, 1.0);  // beads
  }
}

}  // namespace
}  // namespace hopper::video::detail
