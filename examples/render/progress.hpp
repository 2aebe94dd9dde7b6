// A progress bar with ETA on stderr, redrawn at most 5 times a second.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace render {

class progress_bar {
 public:
  explicit progress_bar(std::string label, bool enabled = true)
      : label_(std::move(label)), enabled_(enabled) {}
  // fraction ∈ [0, 1]; `what` is printed after the bar (e.g. "spp 12/256").
  void update(double fraction, const std::string& what) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    if (fraction < 1.0 && now - last_ < std::chrono::milliseconds(200)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = fraction > 0.0 ? elapsed * (1.0 - fraction) / fraction : 0.0;
    const int width = 30, filled = int(fraction * width + 0.5);
    std::fprintf(stderr, "\r%s [%.*s%*s] %5.1f%% %s  %.1fs, ETA %.1fs   ", label_.c_str(), filled,
                 "##############################", width - filled, "", 100.0 * fraction,
                 what.c_str(), elapsed, eta);
    std::fflush(stderr);
  }
  void finish() {
    if (enabled_) std::fprintf(stderr, "\n");
  }

 private:
  std::string label_;
  bool enabled_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_{};
};

}  // namespace render
