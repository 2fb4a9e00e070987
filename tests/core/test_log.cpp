#include <catch2/catch.hpp>

#include <filesystem>
#include <memory>

#include <spdlog/spdlog.h>
#include <unistd.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"

namespace fs = std::filesystem;

TEST_CASE("init_logging writes to a file in the output folder") {
  auto previous = spdlog::default_logger();
  fs::path dir = fs::temp_directory_path() / ("mshape_log_test_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  std::string file = (dir / "run" / "log.txt").string();

  mshape::init_logging({"debug", file, /*console=*/false});
  spdlog::debug("debug message {}", 1);
  spdlog::trace("hidden trace");
  mshape::set_log_level("warn");
  spdlog::info("hidden info");
  spdlog::warn("a warning");
  spdlog::default_logger()->flush();
  std::string text = mshape::read_text_file(file);
  CHECK(text.find("[debug] debug message 1") != std::string::npos);
  CHECK(text.find("[warning] a warning") != std::string::npos);
  CHECK(text.find("hidden") == std::string::npos);

  // A second file sink appends; a re-init keeps writing to the same file.
  std::string second = (dir / "second.txt").string();
  mshape::add_log_file(second);
  spdlog::error("to both");
  spdlog::default_logger()->flush();
  CHECK(mshape::read_text_file(second).find("to both") != std::string::npos);
  CHECK(mshape::read_text_file(file).find("to both") != std::string::npos);

  spdlog::set_default_logger(previous);
  fs::remove_all(dir);
}

TEST_CASE("log level names are checked") {
  CHECK_NOTHROW(mshape::check_log_level("trace"));
  CHECK_NOTHROW(mshape::check_log_level("off"));
  CHECK_THROWS_WITH(mshape::check_log_level("verbose"),
                    Catch::StartsWith("unknown log level 'verbose' (expected one of trace"));
  CHECK_THROWS_AS(mshape::init_logging({"loud", "", false}), mshape::Error);
}

TEST_CASE("init_logging reports an unwritable log file") {
  auto previous = spdlog::default_logger();
  fs::path dir = fs::temp_directory_path() / ("mshape_log_bad_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::string blocker = (dir / "file").string();
  mshape::write_file_atomic(blocker, std::string("x"));
  CHECK_THROWS_WITH(mshape::init_logging({"info", blocker + "/log.txt", false}),
                    Catch::Contains(blocker));
  spdlog::set_default_logger(previous);
  fs::remove_all(dir);
}
