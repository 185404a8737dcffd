#include "progress.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>

namespace hopper::apps {

Progress::Progress(std::string label, double total, std::string unit, bool quiet)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total), enabled_(!quiet && ::isatty(STDERR_FILENO)) {
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

Progress::~Progress() { Finish(); }

void Progress::Update(double done) {
  if (!enabled_ || finished_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(200)) return;
  last_draw_ = now;
  const double elapsed_s = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed_s > 0 ? done / elapsed_s : 0.0;
  const double eta_s = rate > 0 ? (total_ - done) / rate : 0.0;
  const double percent = total_ > 0 ? 100.0 * done / total_ : 0.0;
  std::fprintf(stderr, "\r%s %5.1f %%  %.3g %s/s  ETA %d:%02d   ", label_.c_str(), percent, rate, unit_.c_str(),
               static_cast<int>(eta_s) / 60, static_cast<int>(eta_s) % 60);
  std::fflush(stderr);
}

void Progress::Finish() {
  if (!enabled_ || finished_) return;
  finished_ = true;
  const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  std::fprintf(stderr, "\r%s done in %.1f s%*s\n", label_.c_str(), elapsed_s, 30, "");
}

}  // namespace hopper::apps
