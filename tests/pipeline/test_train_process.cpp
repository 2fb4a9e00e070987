// The train app as a process: two ranks over Gloo on localhost, and a run
// killed with SIGKILL then resumed.

#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "core/fs.h"
#include "io/config.h"
#include "pipeline/trainer.h"
#include "trainer_fixtures.h"

namespace fs = std::filesystem;
namespace p = mshape::pipeline;
using mshape::test::csv_rows;
using mshape::test::temp_dir;
using mshape::test::tiny;

namespace {

// Starts `train` with `args`, stdout+stderr into `log`; returns the pid.
pid_t spawn_train(const std::vector<std::string>& args, const std::string& log) {
  const pid_t pid = ::fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    std::FILE* f = std::freopen(log.c_str(), "w", stdout);
    if (f) ::dup2(::fileno(stdout), 2);
    std::vector<char*> argv;
    std::string bin = MSHAPE_TRAIN_BIN;
    argv.push_back(bin.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    ::execv(bin.c_str(), argv.data());
    std::_Exit(127);
  }
  return pid;
}

// Exit status of `pid`, killing it after `timeout_s` (a hang fails the test
// instead of blocking CI).
int wait_for(pid_t pid, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return -1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -2;
}

std::string config_file(p::TrainOptions o, const std::string& dir) {
  mshape::io::write_resolved_config(dir, o);
  return dir + "/config.yaml";
}

int64_t latest_step(const std::string& run) {
  const std::string name = mshape::read_text_file(run + "/checkpoints/latest");
  return std::stoll(name.substr(5, 8));  // step_XXXXXXXX.pt
}

// True, with a WARN, where this build has no multi-process training to test.
bool no_gloo() {
  if (p::distributed_available()) return false;
  WARN("SKIPPED: this build has no c10d Gloo (pip LibTorch; cmake/torch_features.cmake), so no "
       "multi-process training to test");
  return true;
}

}  // namespace

TEST_CASE("two ranks on localhost train like one process on both streams",
          "[pipeline][distributed]") {
  if (no_gloo()) return;
  auto o = tiny(4);
  o.val_every = 0;
  o.val_samples = 2;
  const auto cfg_dir = temp_dir("dist_cfg"), ranks = temp_dir("dist_ranks"),
             single = temp_dir("dist_single");
  const std::string cfg = config_file(o, cfg_dir);
  const std::string master = "127.0.0.1:" + std::to_string(20000 + ::getpid() % 20000);
  std::vector<pid_t> pids;
  for (int r = 0; r < 2; ++r) {
    pids.push_back(spawn_train({"--config", cfg, "--out", ranks, "--world-size", "2", "--rank",
                                std::to_string(r), "--master", master, "--dist-timeout", "60"},
                               ranks + "/stdout_rank" + std::to_string(r) + ".txt"));
  }
  for (int r = 0; r < 2; ++r) {
    const int status = wait_for(pids[r], 180);
    INFO("rank " << r << ": "
                 << mshape::read_text_file(ranks + "/stdout_rank" + std::to_string(r) + ".txt"));
    CHECK(status == 0);
  }
  // Both ranks checked at the end that they hold rank 0's exact weights.
  CHECK_THAT(mshape::read_text_file(ranks + "/log_rank1.txt"),
             Catch::Contains("max parameter difference of 0"));

  auto o1 = o;
  o1.micro_batches = 2;
  p::train(o1, single, false);
  const auto a =
      mshape::test::checkpoint_params(ranks + "/checkpoints/step_00000004.pt", o.network);
  const auto b =
      mshape::test::checkpoint_params(single + "/checkpoints/step_00000004.pt", o.network);
  REQUIRE(a.size() == b.size());
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!a[i].is_floating_point()) {
      CHECK(torch::equal(a[i], b[i]));
      continue;
    }
    worst = std::max(worst, (a[i] - b[i]).abs().max().item<double>());
  }
  INFO("max parameter difference, 2 ranks vs 1 process x 2 micro-batches: " << worst);
  CHECK(worst < 1e-5);
  // The logged loss is the mean over both streams in either case.
  const auto la = csv_rows(ranks + "/metrics.csv"), lb = csv_rows(single + "/metrics.csv");
  REQUIRE(la.size() == lb.size());
  for (size_t i = 0; i < la.size(); ++i) {
    const double x = std::stod(la[i].substr(la[i].find(',') + 1));
    const double y = std::stod(lb[i].substr(lb[i].find(',') + 1));
    CHECK(std::abs(x - y) <= 1e-4 * std::max(1.0, std::abs(y)));
  }
}

TEST_CASE("a rank that cannot reach the others fails with a clear message",
          "[pipeline][distributed]") {
  if (no_gloo()) return;
  auto o = tiny(2);
  const auto dir = temp_dir("dist_alone");
  const std::string cfg = config_file(o, temp_dir("dist_alone_cfg"));
  const std::string master = "127.0.0.1:" + std::to_string(40000 + ::getpid() % 20000);
  const pid_t pid = spawn_train({"--config", cfg, "--out", dir, "--world-size", "2", "--rank", "1",
                                 "--master", master, "--dist-timeout", "2"},
                                dir + "/stdout.txt");
  CHECK(wait_for(pid, 120) == 1);
  CHECK_THAT(mshape::read_text_file(dir + "/stdout.txt"),
             Catch::Contains("cannot join the process group at " + master));
}

TEST_CASE("a run killed with SIGKILL loses only the steps since its last checkpoint",
          "[pipeline][trainer]") {
  auto o = tiny(1000000);  // longer than the test waits
  o.val_every = 0;
  o.val_samples = 2;
  o.checkpoint_every = 3;
  o.plot_every = 1000;
  const auto dir = temp_dir("killed"), cfg_dir = temp_dir("killed_cfg");
  const std::string cfg = config_file(o, cfg_dir);
  const pid_t pid = spawn_train({"--config", cfg, "--out", dir}, cfg_dir + "/stdout.txt");
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (!fs::exists(dir + "/checkpoints/latest") && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  REQUIRE(fs::exists(dir + "/checkpoints/latest"));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // die mid-way between checkpoints
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  REQUIRE(WIFSIGNALED(status));

  const int64_t saved = latest_step(dir);
  const auto rows = csv_rows(dir + "/metrics.csv");
  REQUIRE(!rows.empty());
  const int64_t reached = std::stoll(rows.back().substr(0, rows.back().find(',')));
  INFO("killed after step " << reached << ", last checkpoint at step " << saved);
  CHECK(reached - saved <= o.checkpoint_every);

  // Resume to a fixed length and compare with an uninterrupted run. Without
  // --config, as the app's interrupt message says: the run's own config.yaml.
  const int64_t total = saved + 4;
  auto o_total = o;
  o_total.steps = total;
  const pid_t resumed =
      spawn_train({"--out", dir, "--resume", "--set", "steps=" + std::to_string(total)},
                  cfg_dir + "/stdout_resumed.txt");
  CHECK(wait_for(resumed, 180) == 0);
  const auto straight = temp_dir("killed_straight");
  p::train(o_total, straight, false);
  CHECK(csv_rows(dir + "/metrics.csv") == csv_rows(straight + "/metrics.csv"));
  char name[64];
  std::snprintf(name, sizeof name, "/checkpoints/step_%08lld.pt", static_cast<long long>(total));
  const auto a = mshape::test::checkpoint_params(dir + name, o.network);
  const auto b = mshape::test::checkpoint_params(straight + name, o.network);
  REQUIRE(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) CHECK(torch::equal(a[i], b[i]));
}
