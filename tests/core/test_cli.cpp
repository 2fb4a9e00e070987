#include <catch2/catch.hpp>

#include <string>
#include <vector>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>

#include "core/cli.h"

namespace {
struct Cli {
  std::string config = "configs/base.yaml";
  std::vector<std::string> sets, inputs;
  std::string output;
  int steps = 10;
  int64_t seed = 0;
  double lr = 0.5;
  bool verbose = false;
  mshape::ArgParser parser{"tool", "Does things."};
  Cli() {
    parser.option("config", &config, "YAML config", "FILE");
    parser.repeated("set", &sets, "override a config key", "KEY=VALUE");
    parser.option("steps", &steps, "number of steps");
    parser.option("seed", &seed, "random seed");
    parser.option("lr", &lr, "learning rate");
    parser.flag("verbose", &verbose, "more output");
    parser.positional("OUTPUT", &output, "output folder");
    parser.positional_list("IMAGE", &inputs, "input images", 1);
  }
  mshape::ArgParser::Result parse(std::vector<std::string> args, std::string* err) {
    return parser.try_parse(args, err);
  }
};
}  // namespace

TEST_CASE("cli parses options, repeated --set and positional lists") {
  Cli c;
  std::string err;
  auto r = c.parse({"out", "--set", "a.b=1", "--steps=25", "a.jpg", "--set=c=[1,2]", "--verbose",
                    "--lr", "1e-3", "--seed", "-7", "b.jpg", "--", "--odd.jpg"},
                   &err);
  REQUIRE(r == mshape::ArgParser::Result::kOk);
  CHECK(err.empty());
  CHECK(c.output == "out");
  CHECK(c.inputs == std::vector<std::string>{"a.jpg", "b.jpg", "--odd.jpg"});
  CHECK(c.sets == std::vector<std::string>{"a.b=1", "c=[1,2]"});
  CHECK(c.steps == 25);
  CHECK(c.seed == -7);
  CHECK(c.lr == Approx(1e-3));
  CHECK(c.verbose);
  CHECK(c.config == "configs/base.yaml");  // default kept
}

TEST_CASE("cli errors are one line") {
  std::string err;
  {
    Cli c;
    CHECK(c.parse({"out", "x.jpg", "--stesp", "3"}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "unknown option '--stesp'");
  }
  {
    Cli c;
    CHECK(c.parse({"out", "x.jpg", "--steps", "many"}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "option --steps: expected an integer, got 'many'");
  }
  {
    Cli c;
    CHECK(c.parse({"out", "x.jpg", "--steps"}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "option --steps needs a value");
  }
  {
    Cli c;
    CHECK(c.parse({"out"}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "expected at least 1 IMAGE argument(s), got 0");
  }
  {
    Cli c;
    CHECK(c.parse({}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "missing argument OUTPUT");
  }
  {
    Cli c;
    CHECK(c.parse({"out", "x", "-v"}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "unknown option '-v'");
  }
  {
    Cli c;
    CHECK(c.parse({"out", "x", "--verbose=maybe"}, &err) == mshape::ArgParser::Result::kError);
    CHECK(err == "option --verbose: expected true or false, got 'maybe'");
  }
}

TEST_CASE("cli help and usage are generated") {
  Cli c;
  std::string err;
  CHECK(c.parse({"--help"}, &err) == mshape::ArgParser::Result::kHelp);
  CHECK(c.parse({"out", "-h"}, &err) == mshape::ArgParser::Result::kHelp);
  CHECK(c.parser.usage() == "usage: tool [options] OUTPUT IMAGE...\n");
  std::string help = c.parser.help();
  CHECK(help.find("Does things.") == 0);
  CHECK(help.find("--config FILE") != std::string::npos);
  CHECK(help.find("[default: 'configs/base.yaml']") != std::string::npos);
  CHECK(help.find("--set KEY=VALUE") != std::string::npos);
  CHECK(help.find("(repeatable)") != std::string::npos);
  CHECK(help.find("--steps N") != std::string::npos);
  CHECK(help.find("[default: 10]") != std::string::npos);
  CHECK(help.find("-h, --help") != std::string::npos);
}

TEST_CASE("cli exits with status 2 on errors") {
  // parse() exits; run it in a child so the test process survives.
  Cli c;
  const char* argv[] = {"tool", "--bogus"};
  // Catch2 v2 has no death tests: fork by hand.
  pid_t pid = fork();
  if (pid == 0) {
    std::freopen("/dev/null", "w", stderr);
    c.parser.parse(2, argv);
    std::_Exit(0);
  }
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 2);
}
