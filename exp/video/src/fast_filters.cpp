// Per-pixel stages of bead detection in few passes (see fast_filters.hpp). Until 2026-12 each was
// a chain of whole-frame OpenCV calls (five passes for the normalisation, four for the maxima
// prefilter, two box filters with their conversions): on a sparse frame these passes, not the
// beads, were most of the time.
#include "fast_filters.hpp"

#include <opencv2/core/hal/hal.hpp>

#include <algorithm>
#include <cstdint>

#include "core/error.hpp"

// The passes are compiled twice, for the baseline x86-64 (SSE2) and for AVX2, and the loader
// picks the one the CPU runs (GCC function multiversioning). Only element-wise operations (no
// sums in another order, no fused multiply-add): both give the same values.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define HOPPER_PIXEL_CLONES __attribute__((target_clones("avx2", "default")))
#define HOPPER_INLINE __attribute__((always_inline)) inline
#else
#define HOPPER_PIXEL_CLONES
#define HOPPER_INLINE inline
#endif

namespace hopper::video::detail {

HOPPER_PIXEL_CLONES void NormaliseBackLit(const cv::Mat& image, const cv::Mat& envelope, cv::Mat* normalised, cv::Mat* fixed) {
  HOPPER_CHECK(image.type() == CV_32FC1 && envelope.type() == CV_32FC1 && image.size() == envelope.size()) << "NormaliseBackLit types";
  normalised->create(image.size(), CV_32F);
  fixed->create(image.size(), CV_16S);
  const int cols = image.cols;
  for (int y = 0; y < image.rows; ++y) {
    const float* in = image.ptr<float>(y);
    const float* b = envelope.ptr<float>(y);
    float* n = normalised->ptr<float>(y);
#pragma omp simd
    for (int x = 0; x < cols; ++x) n[x] = std::max(in[x] / std::max(b[x], 1e-6f), 1e-3f);
  }
  // One call over the whole (continuous) frame, in place, as cv::log does: the same SIMD blocks
  // and the same tail, hence the same values.
  if (normalised->isContinuous()) {
    cv::hal::log32f(normalised->ptr<float>(), normalised->ptr<float>(), static_cast<int>(normalised->total()));
  } else {
    for (int y = 0; y < image.rows; ++y) cv::hal::log32f(normalised->ptr<float>(y), normalised->ptr<float>(y), cols);
  }
  constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: (v + kRound) - kRound rounds |v| < 2^22 half to even
  for (int y = 0; y < image.rows; ++y) {
    float* n = normalised->ptr<float>(y);
    std::int16_t* q = fixed->ptr<std::int16_t>(y);
#pragma omp simd
    for (int x = 0; x < cols; ++x) {
      const float v = -n[x];
      n[x] = v;
      const float r = std::clamp((v * 4096.0f + kRound) - kRound, -32768.0f, 32767.0f);
      q[x] = static_cast<std::int16_t>(r);
    }
  }
}

namespace {

// Row sums of k consecutive pixels (BORDER_REFLECT), exact in 32 bit.
HOPPER_INLINE void RowSums(const cv::Mat& src, int k, std::vector<int>* index, cv::Mat* sums) {
  const int cols = src.cols, h = k / 2;
  index->resize(static_cast<std::size_t>(cols + k - 1));
  for (int i = 0; i < cols + k - 1; ++i) (*index)[i] = cv::borderInterpolate(i - h, cols, cv::BORDER_REFLECT);
  sums->create(src.size(), CV_32S);
  const int* idx = index->data();
  // Interior pixels [lo, hi) sum their k neighbours directly (vectorised across x: k loads per
  // lane instead of a running sum, whose chain is serial); the h pixels at each end go through
  // the reflected index. Integer sums: the same values either way.
  const int lo = std::min(h, cols), hi = std::max(lo, cols - h);
  for (int y = 0; y < src.rows; ++y) {
    const std::int16_t* in = src.ptr<std::int16_t>(y);
    int* out = sums->ptr<int>(y);
    auto reflected = [&](int x) {
      int s = 0;
      for (int j = 0; j < k; ++j) s += in[idx[x + j]];
      return s;
    };
    for (int x = 0; x < lo; ++x) out[x] = reflected(x);
#pragma omp simd
    for (int x = lo; x < hi; ++x) {
      int s = 0;
      for (int j = -h; j <= h; ++j) s += in[x + j];
      out[x] = s;
    }
    for (int x = hi; x < cols; ++x) out[x] = reflected(x);
  }
}

// Column sums of k rows of `sums` (BORDER_REFLECT), times `scale`, rounded half to even in float
// as OpenCV's vectorised box filter does (the sum is exact: the rounding of s / k^2 never sits
// at a tie, k^2 being odd), saturated to 16 bit, then times out_scale.
template <typename Out>
HOPPER_INLINE void ColumnMeans(const cv::Mat& sums, int k, float out_scale, std::vector<int>* index, std::vector<int>* acc, cv::Mat* dst) {
  const int rows = sums.rows, cols = sums.cols, h = k / 2;
  index->resize(static_cast<std::size_t>(rows + k - 1));
  for (int i = 0; i < rows + k - 1; ++i) (*index)[i] = cv::borderInterpolate(i - h, rows, cv::BORDER_REFLECT);
  acc->assign(static_cast<std::size_t>(cols), 0);
  int* a = acc->data();
  const int* idx = index->data();
  for (int j = 0; j < k; ++j) {
    const int* in = sums.ptr<int>(idx[j]);
#pragma omp simd
    for (int x = 0; x < cols; ++x) a[x] += in[x];
  }
  const float scale = 1.0f / static_cast<float>(k * k);
  constexpr float kRound = 12582912.0f;
  for (int y = 0; y < rows; ++y) {
    if (y > 0) {
      const int* add = sums.ptr<int>(idx[y + k - 1]);
      const int* sub = sums.ptr<int>(idx[y - 1]);
#pragma omp simd
      for (int x = 0; x < cols; ++x) a[x] += add[x] - sub[x];
    }
    Out* out = dst->ptr<Out>(y);
#pragma omp simd
    for (int x = 0; x < cols; ++x) {
      const float r = std::clamp((static_cast<float>(a[x]) * scale + kRound) - kRound, -32768.0f, 32767.0f);
      out[x] = static_cast<Out>(r * out_scale);
    }
  }
}

}  // namespace

HOPPER_PIXEL_CLONES void BoxBlurTwice16(const cv::Mat& src, int k, float scale, cv::Mat* dst) {
  HOPPER_CHECK(src.type() == CV_16SC1 && k >= 1 && k % 2 == 1) << "BoxBlurTwice16 input";
  thread_local cv::Mat sums, once;
  thread_local std::vector<int> index, acc;
  once.create(src.size(), CV_16S);
  dst->create(src.size(), CV_32F);
  RowSums(src, k, &index, &sums);
  ColumnMeans<std::int16_t>(sums, k, 1.0f, &index, &acc, &once);
  RowSums(once, k, &index, &sums);
  ColumnMeans<float>(sums, k, scale, &index, &acc, dst);
}

HOPPER_PIXEL_CLONES void LocalPeaks(const cv::Mat& values, float min_signal, cv::Mat* peaks) {
  HOPPER_CHECK(values.type() == CV_32FC1) << "LocalPeaks input";
  peaks->create(values.size(), CV_8U);
  const int rows = values.rows, cols = values.cols;
  for (int y = 0; y < rows; ++y) {
    const float* up = values.ptr<float>(std::max(0, y - 1));
    const float* row = values.ptr<float>(y);
    const float* down = values.ptr<float>(std::min(rows - 1, y + 1));
    std::uint8_t* out = peaks->ptr<std::uint8_t>(y);
    auto at = [&](int x) {
      const int l = std::max(0, x - 1), r = std::min(cols - 1, x + 1);
      const float v = row[x];
      const bool p = v >= min_signal && v >= up[l] && v >= up[x] && v >= up[r] && v >= row[l] && v >= row[r] && v >= down[l] &&
                     v >= down[x] && v >= down[r];
      return static_cast<std::uint8_t>(p ? 255 : 0);
    };
    out[0] = at(0);
    if (cols > 1) out[cols - 1] = at(cols - 1);
#pragma omp simd
    for (int x = 1; x < cols - 1; ++x) {
      const float v = row[x];
      const bool p = (v >= min_signal) & (v >= up[x - 1]) & (v >= up[x]) & (v >= up[x + 1]) & (v >= row[x - 1]) & (v >= row[x + 1]) &
                     (v >= down[x - 1]) & (v >= down[x]) & (v >= down[x + 1]);
      out[x] = p ? 255 : 0;
    }
  }
}

}  // namespace hopper::video::detail
