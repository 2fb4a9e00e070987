#include "core/log.h"

#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "core/console.h"
#include "core/error.h"
#include "core/fs.h"

namespace mshape {

namespace detail {

namespace {
std::string& live_line() {
  static std::string line;
  return line;
}
}  // namespace

std::mutex& console_mutex() {
  static std::mutex m;
  return m;
}

void set_live_progress_line(const std::string& line) { live_line() = line; }

void erase_live_line() {
  if (live_line().empty()) return;
  std::fputs("\r\033[K", stdout);
}

void redraw_live_line() {
  if (live_line().empty()) return;
  std::fputs(live_line().c_str(), stdout);
  std::fflush(stdout);
}

bool stdout_is_tty() { return ::isatty(STDOUT_FILENO) == 1; }

}  // namespace detail

namespace {

// Console sink that shares stdout with an in-place progress bar: it erases the
// bar's line, prints the message (coloured on a terminal, via spdlog's own
// colour sink) and redraws the bar, all under the console mutex.
class ConsoleSink : public spdlog::sinks::sink {
 public:
  ConsoleSink() : inner_(std::make_unique<spdlog::sinks::stdout_color_sink_st>()) {}
  void log(const spdlog::details::log_msg& msg) override {
    std::lock_guard<std::mutex> lock(detail::console_mutex());
    detail::erase_live_line();
    inner_->log(msg);
    inner_->flush();
    detail::redraw_live_line();
  }
  void flush() override {
    std::lock_guard<std::mutex> lock(detail::console_mutex());
    inner_->flush();
  }
  void set_pattern(const std::string& pattern) override {
    std::lock_guard<std::mutex> lock(detail::console_mutex());
    inner_->set_pattern(pattern);
  }
  void set_formatter(std::unique_ptr<spdlog::formatter> formatter) override {
    std::lock_guard<std::mutex> lock(detail::console_mutex());
    inner_->set_formatter(std::move(formatter));
  }

 private:
  std::unique_ptr<spdlog::sinks::stdout_color_sink_st> inner_;
};

constexpr const char* kLevelNames = "trace, debug, info, warn, error, critical, off";

spdlog::level::level_enum parse_level(const std::string& name) {
  // spdlog::level::from_str maps unknown names to "off" silently; be strict.
  static const std::vector<std::pair<std::string, spdlog::level::level_enum>> levels = {
      {"trace", spdlog::level::trace},       {"debug", spdlog::level::debug},
      {"info", spdlog::level::info},         {"warn", spdlog::level::warn},
      {"warning", spdlog::level::warn},      {"error", spdlog::level::err},
      {"critical", spdlog::level::critical}, {"off", spdlog::level::off}};
  for (const auto& [n, l] : levels)
    if (n == name) return l;
  fail("unknown log level '", name, "' (expected one of ", kLevelNames, ")");
}

std::shared_ptr<spdlog::sinks::sink> make_file_sink(const std::string& path) {
  std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) make_dirs(parent.string());
  try {
    auto sink = std::make_shared<spdlog::sinks::basic_file_sink_mt>(path, /*truncate=*/false);
    sink->set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%l] %v");
    sink->set_level(spdlog::level::trace);
    return sink;
  } catch (const spdlog::spdlog_ex& e) {
    fail(path, ": cannot open log file: ", e.what());
  }
}

}  // namespace

void check_log_level(const std::string& level) { (void)parse_level(level); }

void set_log_level(const std::string& level) { spdlog::set_level(parse_level(level)); }

void init_logging(const LogOptions& options) {
  spdlog::level::level_enum level = parse_level(options.level);
  std::vector<spdlog::sink_ptr> sinks;
  if (options.console) {
    auto console = std::make_shared<ConsoleSink>();
    console->set_pattern("%^[%H:%M:%S %L]%$ %v");
    sinks.push_back(console);
  }
  if (!options.file.empty()) sinks.push_back(make_file_sink(options.file));
  auto logger = std::make_shared<spdlog::logger>("mshape", sinks.begin(), sinks.end());
  logger->set_level(level);
  // Warnings and errors reach the file at once (a crash right after must not
  // lose them); lower levels are flushed by the OS buffer or at exit.
  logger->flush_on(spdlog::level::warn);
  spdlog::set_default_logger(logger);
}

void add_log_file(const std::string& path) {
  std::shared_ptr<spdlog::logger> logger = spdlog::default_logger();
  logger->sinks().push_back(make_file_sink(path));
}

}  // namespace mshape
