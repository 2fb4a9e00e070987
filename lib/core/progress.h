#pragma once
// Progress bar for long loops: count, rate (items/s) and ETA, plus a free-form
// postfix (e.g. current losses).
//   - stdout is a terminal: one line redrawn in place (\r) at most
//     `redraw_interval_s` apart; log lines printed meanwhile through spdlog
//     appear above it (core/log.h's console sink erases and redraws it).
//   - otherwise (files, CI): a spdlog info line every `log_interval_s`.
// finish() (or the destructor) prints the final line once. tick() and
// set_postfix() are thread-safe; tick() is cheap (one atomic add and a clock
// read) so it may be called per item from parallel workers.
//
//   mshape::ProgressBar bar(steps, "train");
//   for (...) { ...; bar.set_postfix(fmt::format("loss={:.4f}", loss)); bar.tick(); }
//   bar.finish();

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace mshape {

struct ProgressOptions {
  enum class Mode { kAuto, kTerminal, kLog };
  Mode mode = Mode::kAuto;         // kAuto: kTerminal iff stdout is a terminal
  double redraw_interval_s = 0.1;  // terminal mode: at most ~10 redraws/s
  double log_interval_s = 10.0;    // log mode: one line per interval (0: every tick)
  int bar_width = 24;              // characters of the [#####....] bar; 0 hides it
};

class ProgressBar {
 public:
  // total <= 0: unknown length (count and rate only, no percentage or ETA).
  ProgressBar(int64_t total, std::string label, ProgressOptions options = {});
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  void tick(int64_t n = 1);
  // Counts n items done before this bar started (a resumed job): they show in
  // the count and the percentage but not in the rate or the ETA.
  void skip(int64_t n);
  void set_postfix(const std::string& postfix);
  // Prints the final line (terminal: completes the in-place line and moves to
  // the next; log mode: one info line). Idempotent.
  void finish();

  int64_t count() const { return count_.load(std::memory_order_relaxed); }
  int64_t total() const { return total_; }
  bool terminal() const { return terminal_; }
  // The status text as it would be printed now, e.g.
  // "train [#####.....] 50/100 50% 12.3 it/s ETA 00:04 | loss=0.1".
  std::string line() const;

 private:
  using Clock = std::chrono::steady_clock;
  void maybe_draw(bool force);
  std::string line_locked(int64_t count, double elapsed_s) const;

  int64_t total_;
  std::string label_;
  ProgressOptions options_;
  bool terminal_ = false;
  Clock::time_point start_;
  std::atomic<int64_t> count_{0};
  std::atomic<int64_t> skipped_{0};       // items counted by skip(), not timed
  std::atomic<int64_t> next_draw_ns_{0};  // since start_
  mutable std::mutex mutex_;              // guards postfix_, finished_, drawing
  std::string postfix_;
  bool finished_ = false;
};

// "01:02:03" for >= 1 hour, else "02:03"; "--:--" for negative or non-finite.
std::string format_duration(double seconds);

}  // namespace mshape
