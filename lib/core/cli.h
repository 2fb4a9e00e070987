#pragma once
// The apps' command line: CLI11 (CLI::App) does the parsing; this adds the
// project's conventions on top. Options are declared with CLI11's own API and
// fill the variable they name (which keeps its default, shown in --help, when
// the option is not given):
//
//   mshape::Cli cli("train", "Trains the distribution predictor.");
//   std::string config; std::vector<std::string> sets; int steps = 100;
//   mshape::add_config_options(cli, &config, &sets, "YAML config");  // --config, --set
//   cli.add_option("--steps", steps, "number of steps");
//   cli.parse_or_exit(argc, argv);
//
// --help / -h prints the help to stdout and exits 0. Any error (unknown
// option, missing or malformed value, missing positional) prints one line
// "<program>: <message> (run '<program> --help')" to stderr and exits 2;
// try_parse() reports it instead. Accepted forms are CLI11's: --name value,
// --name=value, --flag, positionals anywhere, "--" ends option parsing.

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace mshape {

class Cli : public CLI::App {
 public:
  Cli(const std::string& program, const std::string& description);

  // Parses argv[1..]; exits as described above on --help or an error.
  void parse_or_exit(int argc, const char* const* argv);

  enum class Result { kOk, kHelp, kError };
  // Like parse_or_exit() but never exits: kHelp for --help, kError with the
  // one-line message in *error. args excludes the program name, in order.
  Result try_parse(const std::vector<std::string>& args, std::string* error);

  // "usage: <program> [options] ..." (the first line of help()).
  std::string usage() const;
};

// An option that may be given several times, one value each (--set a=1
// --set b=2); the values are appended to *out in order.
CLI::Option* add_repeated(CLI::App& app, const std::string& name, std::vector<std::string>* out,
                          const std::string& help, const std::string& metavar = "VALUE");

// The shared config flags: --config FILE and repeatable --set KEY=VALUE
// (io/config.h applies them: file first, then the overrides in order).
void add_config_options(CLI::App& app, std::string* config_path, std::vector<std::string>* sets,
                        const std::string& config_help,
                        const std::string& set_example = "--set key=value");

}  // namespace mshape
