// Progress on a terminal: "label  42.0 %  1234 steps/s  ETA 0:12" rewritten in place on stderr.
// Silent when stderr is not a terminal or when quiet is set, so logs and CI stay clean.
#pragma once

#include <chrono>
#include <string>

namespace hopper::apps {

class Progress {
 public:
  Progress(std::string label, double total, std::string unit, bool quiet);
  ~Progress();
  // `done` in the same unit as total; redraws at most ~5 times a second.
  void Update(double done);
  void Finish();
  bool enabled() const { return enabled_; }

 private:
  std::string label_, unit_;
  double total_;
  bool enabled_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace hopper::apps
