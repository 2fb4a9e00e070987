#include "core/progress.h"

#include <cmath>
#include <cstdio>

#include <spdlog/spdlog.h>

#include "core/console.h"

namespace mshape {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  int64_t s = static_cast<int64_t>(std::llround(seconds));
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof(buf), "%02lld:%02lld:%02lld", static_cast<long long>(s / 3600),
                  static_cast<long long>((s / 60) % 60), static_cast<long long>(s % 60));
  else
    std::snprintf(buf, sizeof(buf), "%02lld:%02lld", static_cast<long long>(s / 60),
                  static_cast<long long>(s % 60));
  return buf;
}

ProgressBar::ProgressBar(int64_t total, std::string label, ProgressOptions options)
    : total_(total), label_(std::move(label)), options_(options), start_(Clock::now()) {
  switch (options_.mode) {
    case ProgressOptions::Mode::kAuto:
      terminal_ = detail::stdout_is_tty();
      break;
    case ProgressOptions::Mode::kTerminal:
      terminal_ = true;
      break;
    case ProgressOptions::Mode::kLog:
      terminal_ = false;
      break;
  }
  // Log mode: the first line only after one interval (short loops stay quiet
  // until finish()); terminal mode: draw at once.
  double first = terminal_ ? 0.0 : options_.log_interval_s;
  next_draw_ns_.store(static_cast<int64_t>(first * 1e9));
  if (terminal_) maybe_draw(true);
}

ProgressBar::~ProgressBar() {
  try {
    finish();
  } catch (...) {
    // Never throw from a destructor; a failed final line is not worth a crash.
  }
}

void ProgressBar::tick(int64_t n) {
  count_.fetch_add(n, std::memory_order_relaxed);
  maybe_draw(false);
}

void ProgressBar::skip(int64_t n) {
  skipped_.fetch_add(n, std::memory_order_relaxed);
  count_.fetch_add(n, std::memory_order_relaxed);
}

void ProgressBar::set_postfix(const std::string& postfix) {
  std::lock_guard<std::mutex> lock(mutex_);
  postfix_ = postfix;
}

std::string ProgressBar::line() const {
  std::lock_guard<std::mutex> lock(mutex_);
  double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
  return line_locked(count(), elapsed);
}

std::string ProgressBar::line_locked(int64_t count, double elapsed_s) const {
  std::string out = label_;
  char buf[96];
  if (total_ > 0) {
    double frac = std::min(1.0, static_cast<double>(count) / static_cast<double>(total_));
    if (options_.bar_width > 0) {
      int filled = static_cast<int>(frac * options_.bar_width);
      out += " [";
      out.append(static_cast<size_t>(filled), '#');
      out.append(static_cast<size_t>(options_.bar_width - filled), '.');
      out += "]";
    }
    std::snprintf(buf, sizeof(buf), " %lld/%lld %3.0f%%", static_cast<long long>(count),
                  static_cast<long long>(total_), 100.0 * frac);
  } else {
    std::snprintf(buf, sizeof(buf), " %lld", static_cast<long long>(count));
  }
  out += buf;
  const int64_t timed = count - skipped_.load(std::memory_order_relaxed);
  double rate = elapsed_s > 0 ? static_cast<double>(timed) / elapsed_s : 0.0;
  if (rate >= 100)
    std::snprintf(buf, sizeof(buf), " %.0f it/s", rate);
  else
    std::snprintf(buf, sizeof(buf), " %.3g it/s", rate);
  out += buf;
  if (total_ > 0) {
    if (count >= total_) {
      out += " " + format_duration(elapsed_s);
    } else {
      double eta = rate > 0 ? static_cast<double>(total_ - count) / rate : -1.0;
      out += " ETA " + format_duration(eta);
    }
  } else {
    out += " " + format_duration(elapsed_s);
  }
  if (!postfix_.empty()) out += " | " + postfix_;
  return out;
}

void ProgressBar::maybe_draw(bool force) {
  int64_t now_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - start_).count();
  if (!force && now_ns < next_draw_ns_.load(std::memory_order_relaxed)) return;
  // Only one thread draws; others keep counting rather than wait.
  std::unique_lock<std::mutex> lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock() || finished_) return;
  double interval = terminal_ ? options_.redraw_interval_s : options_.log_interval_s;
  next_draw_ns_.store(now_ns + static_cast<int64_t>(interval * 1e9), std::memory_order_relaxed);
  std::string text = line_locked(count(), now_ns * 1e-9);
  if (terminal_) {
    std::lock_guard<std::mutex> console(detail::console_mutex());
    // \033[K clears what is left of a longer previous line.
    std::string drawn = "\r" + text + "\033[K";
    std::fputs(drawn.c_str(), stdout);
    std::fflush(stdout);
    detail::set_live_progress_line(drawn);
  } else {
    spdlog::info("{}", text);
  }
}

void ProgressBar::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
  std::string text = line_locked(count(), elapsed);
  if (terminal_) {
    std::lock_guard<std::mutex> console(detail::console_mutex());
    detail::set_live_progress_line("");
    std::string drawn = "\r" + text + "\033[K\n";
    std::fputs(drawn.c_str(), stdout);
    std::fflush(stdout);
  } else {
    spdlog::info("{}", text);
  }
}

}  // namespace mshape
