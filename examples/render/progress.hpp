// Progress on stderr: on a terminal, a bar with ETA redrawn in place at most 5 times a second;
// otherwise (a log file, CI) a plain line every 5 seconds, so logs hold no carriage returns.
#pragma once

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace render {

class progress_bar {
 public:
  explicit progress_bar(std::string label, bool enabled = true)
      : label_(std::move(label)), enabled_(enabled), terminal_(isatty(fileno(stderr)) == 1) {}
  // fraction ∈ [0, 1]; `what` is printed after the bar (e.g. "spp 12/256").
  void update(double fraction, const std::string& what) {
    if (!enabled_) return;
    const auto now = std::chrono::steady_clock::now();
    const auto period =
        terminal_ ? std::chrono::milliseconds(200) : std::chrono::milliseconds(5000);
    if (now - last_ < period && !(terminal_ && fraction >= 1.0)) return;
    if (last_ == std::chrono::steady_clock::time_point{} && !terminal_) {
      last_ = now;  // the first plain line after 5 s, not at once
      return;
    }
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = fraction > 0.0 ? elapsed * (1.0 - fraction) / fraction : 0.0;
    if (terminal_) {
      const int width = 30, filled = int(fraction * width + 0.5);
      std::fprintf(stderr, "\r%s [%.*s%*s] %5.1f%% %s  %.1fs, ETA %.1fs   ", label_.c_str(), filled,
                   "##############################", width - filled, "", 100.0 * fraction,
                   what.c_str(), elapsed, eta);
    } else {
      std::fprintf(stderr, "%s: %.0f%% %s, %.0f s, ETA %.0f s\n", label_.c_str(), 100.0 * fraction,
                   what.c_str(), elapsed, eta);
    }
    std::fflush(stderr);
  }
  void finish() {
    if (enabled_ && terminal_) std::fprintf(stderr, "\n");
  }

 private:
  std::string label_;
  bool enabled_, terminal_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_{};
};

}  // namespace render
