#include <catch2/catch.hpp>

#include <memory>
#include <sstream>
#include <thread>
#include <vector>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "core/progress.h"

namespace {
// Routes the default logger into a string for the lifetime of the object.
struct CaptureLog {
  std::ostringstream out;
  std::shared_ptr<spdlog::logger> previous = spdlog::default_logger();
  CaptureLog() {
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(out);
    sink->set_pattern("%v");
    auto logger = std::make_shared<spdlog::logger>("capture", sink);
    logger->set_level(spdlog::level::info);
    spdlog::set_default_logger(logger);
  }
  ~CaptureLog() { spdlog::set_default_logger(previous); }
  std::vector<std::string> lines() {
    std::vector<std::string> v;
    std::istringstream in(out.str());
    for (std::string l; std::getline(in, l);) v.push_back(l);
    return v;
  }
};

mshape::ProgressOptions log_mode(double interval) {
  mshape::ProgressOptions o;
  o.mode = mshape::ProgressOptions::Mode::kLog;
  o.log_interval_s = interval;
  return o;
}
}  // namespace

TEST_CASE("progress bar falls back to log lines when stdout is not a terminal") {
  mshape::ProgressOptions auto_mode;
  mshape::ProgressBar probe(1, "probe", auto_mode);
  CHECK(probe.terminal() == (::isatty(STDOUT_FILENO) == 1));
  probe.finish();

  CaptureLog capture;
  {
    mshape::ProgressBar bar(4, "fit", log_mode(0.0));  // interval 0: a line per tick
    CHECK_FALSE(bar.terminal());
    for (int i = 0; i < 4; ++i) {
      bar.set_postfix("loss=" + std::to_string(i));
      bar.tick();
    }
    bar.finish();
    bar.finish();  // idempotent
  }                // destructor after finish() prints nothing more
  auto lines = capture.lines();
  REQUIRE(lines.size() == 5);  // 4 ticks + final line
  CHECK(lines[0].find("fit") == 0);
  CHECK(lines[0].find("1/4") != std::string::npos);
  CHECK(lines[0].find("25%") != std::string::npos);
  CHECK(lines[0].find("it/s") != std::string::npos);
  CHECK(lines[0].find("ETA") != std::string::npos);
  CHECK(lines[0].find("| loss=0") != std::string::npos);
  CHECK(lines[4].find("4/4 100%") != std::string::npos);
  CHECK(lines[4].find("| loss=3") != std::string::npos);
}

TEST_CASE("progress bar in log mode logs at most once per interval") {
  CaptureLog capture;
  {
    mshape::ProgressBar bar(1000, "slow", log_mode(60.0));
    for (int i = 0; i < 1000; ++i) bar.tick();
  }  // destructor finishes
  auto lines = capture.lines();
  REQUIRE(lines.size() == 1);  // only the final line within one interval
  CHECK(lines[0].find("1000/1000") != std::string::npos);

  CaptureLog capture2;
  {
    mshape::ProgressBar bar(3, "periodic", log_mode(0.5));
    bar.tick();
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    bar.tick();  // one interval passed: logs
    bar.tick();  // too soon: silent
    bar.finish();
  }
  lines = capture2.lines();
  REQUIRE(lines.size() == 2);
  CHECK(lines[0].find("2/3") != std::string::npos);
  CHECK(lines[1].find("3/3") != std::string::npos);
}

TEST_CASE("progress bar counts ticks from many threads and handles unknown totals") {
  CaptureLog capture;
  mshape::ProgressBar bar(0, "stream", log_mode(0.0));
  std::vector<std::thread> pool;
  for (int t = 0; t < 4; ++t)
    pool.emplace_back([&] {
      for (int i = 0; i < 2500; ++i) bar.tick();
    });
  for (auto& th : pool) th.join();
  CHECK(bar.count() == 10000);
  std::string line = bar.line();
  CHECK(line.find("stream 10000") == 0);
  CHECK(line.find("%") == std::string::npos);
  CHECK(line.find("ETA") == std::string::npos);
  bar.finish();
}

TEST_CASE("progress bar in terminal mode renders the bar") {
  mshape::ProgressOptions o;
  o.mode = mshape::ProgressOptions::Mode::kTerminal;
  o.bar_width = 10;
  mshape::ProgressBar bar(10, "draw", o);
  bar.tick(5);
  CHECK(bar.line().find("draw [#####.....] 5/10  50%") == 0);
  bar.finish();
}

TEST_CASE("progress bar of a resumed job times only its own items") {
  mshape::ProgressBar bar(1000, "resumed", log_mode(1e9));
  bar.skip(900);  // done by an earlier process
  const std::string line = bar.line();
  CHECK(line.find("900/1000") != std::string::npos);
  // No item timed yet: rate 0 and no ETA, not 900 items over a few microseconds.
  CHECK(line.find(" 0 it/s ETA --:--") != std::string::npos);
  bar.tick(1);
  CHECK(bar.count() == 901);
  bar.finish();
}

TEST_CASE("format_duration") {
  CHECK(mshape::format_duration(0) == "00:00");
  CHECK(mshape::format_duration(75.4) == "01:15");
  CHECK(mshape::format_duration(3725) == "01:02:05");
  CHECK(mshape::format_duration(-1) == "--:--");
}
