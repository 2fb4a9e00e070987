#pragma once
// Logging setup for apps. Libraries never configure logging: they just call
// spdlog::info(...), spdlog::warn(...) etc. on the default logger, which
// init_logging() replaces with one shared logger writing to
//   - the console (stdout; coloured when it is a terminal), and
//   - optionally a file, e.g. <output folder>/log.txt, with timestamps.
// The console sink writes to stdout, like the progress bar, and cooperates with core/progress.h: a
// progress bar being redrawn in place is cleared before a log line and redrawn after it.
//
//   mshape::init_logging({"info", out_dir + "/log.txt"});
//   spdlog::info("training {} steps", n);

#include <string>

namespace mshape {

struct LogOptions {
  std::string level = "info";  // trace, debug, info, warn, error, critical, off
  std::string file;            // log file path ("" = console only); parents are created
  bool console = true;         // false: file only (tests, batch jobs)
};

// Installs the shared default logger (replacing any earlier one); safe to call
// again, e.g. once the output folder is known. Throws mshape::Error on an
// unknown level name or an unwritable file.
void init_logging(const LogOptions& options = {});

// Adds a file sink to the current default logger (appending); parents created.
void add_log_file(const std::string& path);

// Sets the level of the default logger; throws on an unknown name.
void set_log_level(const std::string& level);

// Validates a level name; throws mshape::Error("unknown log level 'x' (expected
// one of trace, debug, info, warn, error, critical, off)").
void check_log_level(const std::string& level);

}  // namespace mshape
