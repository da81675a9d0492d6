#pragma once
// A progress bar with elapsed time and ETA on stderr, for the long commands (dataset build,
// benchmark). On a terminal it redraws in place at most 5 times a second; into a file or pipe it
// writes one line per 10% instead, so logs stay readable.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>

namespace robustcap::cli {

class ProgressBar {
 public:
  // `unit` names what is counted ("files", "clips").
  ProgressBar(std::string unit, bool enabled) : unit_(std::move(unit)), enabled_(enabled), tty_(isatty(2) != 0) {}

  // `done` of `total` finished; `extra` is appended ("1234 clips").
  void update(int done, int total, const std::string& extra = {}) {
    update(total > 0 ? static_cast<double>(done) / total : 1.0, done, total, extra);
  }
  // The same with the work's `fraction` given apart from the count (items in progress counted in
  // part), for the bar and the ETA.
  void update(double fraction, int done, int total, const std::string& extra) {
    if (!enabled_) return;
    const auto now = Clock::now();
    const bool finished = done >= total;
    if (tty_) {
      if (!finished && now - last_draw_ < std::chrono::milliseconds(200)) return;
    } else {
      const int decile = static_cast<int>(fraction * 10);
      if (!finished && decile == last_decile_) return;
      last_decile_ = decile;
    }
    last_draw_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta = fraction > 0 ? elapsed * (1.0 - fraction) / fraction : 0.0;
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(fraction * kWidth + 0.5);
    std::fprintf(stderr, "%s[%s%s] %3.0f%%  %d/%d %s%s%s  %s elapsed  ETA %s%s", tty_ ? "\r" : "",
                 std::string(filled, '#').c_str(), std::string(kWidth - filled, '.').c_str(), 100.0 * fraction, done,
                 total, unit_.c_str(), extra.empty() ? "" : "  ", extra.c_str(), duration(elapsed).c_str(),
                 finished ? "0s" : duration(eta).c_str(), tty_ && !finished ? "   " : "\n");
    std::fflush(stderr);
  }

  // Ends an unfinished bar's line before other output.
  void interrupt() {
    if (enabled_ && tty_) std::fprintf(stderr, "\r\033[K");
  }

 private:
  using Clock = std::chrono::steady_clock;
  static std::string duration(double seconds) {
    char text[32];
    const long s = static_cast<long>(seconds + 0.5);
    if (s >= 3600) std::snprintf(text, sizeof text, "%ldh%02ldm", s / 3600, (s / 60) % 60);
    else if (s >= 60) std::snprintf(text, sizeof text, "%ldm%02lds", s / 60, s % 60);
    else std::snprintf(text, sizeof text, "%lds", s);
    return text;
  }
  std::string unit_;
  bool enabled_;
  bool tty_;
  Clock::time_point start_ = Clock::now();
  Clock::time_point last_draw_{};
  int last_decile_ = -1;
};

}  // namespace robustcap::cli
