// What core/cli.h adds on top of CLI11: help/error results, one-line errors,
// exit status 2, --set's one-value-per-occurrence rule, defaults in --help.
#include <catch2/catch.hpp>

#include <string>
#include <vector>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include "core/cli.h"

namespace {
struct Tool {
  std::string config = "configs/base.yaml";
  std::vector<std::string> sets, inputs;
  std::string output;
  int steps = 10;
  int64_t seed = 0;
  double lr = 0.5;
  bool verbose = false;
  mshape::Cli cli{"tool", "Does things."};
  Tool() {
    mshape::add_config_options(cli, &config, &sets, "YAML config");
    cli.add_option("--steps", steps, "number of steps");
    cli.add_option("--seed", seed, "random seed");
    cli.add_option("--lr", lr, "learning rate");
    cli.add_flag("--verbose", verbose, "more output");
    cli.add_option("OUTPUT", output, "output folder")->required();
    cli.add_option("IMAGE", inputs, "input images")->required();
  }
  mshape::Cli::Result parse(std::vector<std::string> args, std::string* err) {
    return cli.try_parse(args, err);
  }
};
}  // namespace

TEST_CASE("cli: options, repeated --set and positional lists, in order") {
  Tool t;
  std::string err;
  auto r = t.parse({"out", "--set", "a.b=1", "--steps=25", "a.jpg", "--set=c=[1,2]", "--verbose",
                    "--lr", "1e-3", "--seed", "-7", "b.jpg", "--", "--odd.jpg"},
                   &err);
  REQUIRE(r == mshape::Cli::Result::kOk);
  CHECK(err.empty());
  CHECK(t.output == "out");
  // --set takes one value each time: a.jpg after it is a positional.
  CHECK(t.inputs == std::vector<std::string>{"a.jpg", "b.jpg", "--odd.jpg"});
  CHECK(t.sets == std::vector<std::string>{"a.b=1", "c=[1,2]"});
  CHECK(t.steps == 25);
  CHECK(t.seed == -7);
  CHECK(t.lr == Approx(1e-3));
  CHECK(t.verbose);
  CHECK(t.config == "configs/base.yaml");  // default kept
}

TEST_CASE("cli: errors are one line") {
  const std::vector<std::vector<std::string>> bad = {
      {"out", "x.jpg", "--stesp", "3"}, {"out", "x.jpg", "--steps", "many"},
      {"out", "x.jpg", "--steps"},      {"out"},
      {},                               {"out", "x", "-v"},
      {"out", "x", "--verbose=maybe"}};
  for (const auto& args : bad) {
    Tool t;
    std::string err;
    CHECK(t.parse(args, &err) == mshape::Cli::Result::kError);
    CHECK(!err.empty());
    CHECK(err.find('\n') == std::string::npos);
  }
  Tool t;
  std::string err;
  t.parse({"out", "x.jpg", "--stesp", "3"}, &err);
  CHECK(err.find("--stesp") != std::string::npos);
}

TEST_CASE("cli: help shows metavars, defaults and repeatable options") {
  Tool t;
  std::string err;
  CHECK(t.parse({"--help"}, &err) == mshape::Cli::Result::kHelp);
  Tool t2;
  CHECK(t2.parse({"out", "-h"}, &err) == mshape::Cli::Result::kHelp);
  CHECK(t.cli.usage().find("tool") != std::string::npos);
  std::string help = t.cli.help();
  CHECK(help.find("Does things.") == 0);
  CHECK(help.find("--config FILE") != std::string::npos);
  CHECK(help.find("configs/base.yaml") != std::string::npos);
  CHECK(help.find("--set KEY=VALUE") != std::string::npos);
  CHECK(help.find("(repeatable)") != std::string::npos);
  CHECK(help.find("=10") != std::string::npos);  // --steps' default
}

TEST_CASE("cli: parse_or_exit exits 2 on errors, 0 on --help") {
  // parse_or_exit() exits; run it in a child so the test process survives
  // (Catch2 v2 has no death tests).
  auto status_of = [](const char* arg) {
    pid_t pid = fork();
    if (pid == 0) {
      std::freopen("/dev/null", "w", stderr);
      std::freopen("/dev/null", "w", stdout);
      Tool t;
      const char* argv[] = {"tool", arg, "out", "x.jpg"};
      t.cli.parse_or_exit(4, argv);
      std::_Exit(7);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  CHECK(status_of("--bogus") == 2);
  CHECK(status_of("--help") == 0);
  CHECK(status_of("--verbose") == 7);  // parsed: returns to the caller
}
