#pragma once
// A small command-line parser for apps. Options are declared with a pointer
// to the variable they fill (which keeps its default when the option is not
// given); --help / -h prints the generated help. Errors (unknown option,
// missing or malformed value, missing positional) print one line plus the
// usage to stderr and exit with status 2; try_parse() reports them instead.
//
//   mshape::ArgParser cli("train", "Trains the distribution predictor.");
//   std::string config; std::vector<std::string> sets; int steps = 100;
//   cli.option("config", &config, "YAML config file", "FILE");
//   cli.repeated("set", &sets, "override a config key (repeatable)", "KEY=VALUE");
//   cli.option("steps", &steps, "number of steps");
//   cli.parse(argc, argv);
//
// Accepted forms: --name value, --name=value, --flag, and positionals anywhere;
// "--" ends option parsing.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace mshape {

class ArgParser {
 public:
  ArgParser(std::string program, std::string description);

  // Boolean switch: --name sets *out = true (--name=false / --name=true too).
  void flag(const std::string& name, bool* out, const std::string& help);
  // Option with one value.
  void option(const std::string& name, std::string* out, const std::string& help,
              const std::string& metavar = "VALUE");
  void option(const std::string& name, int* out, const std::string& help,
              const std::string& metavar = "N");
  void option(const std::string& name, int64_t* out, const std::string& help,
              const std::string& metavar = "N");
  void option(const std::string& name, double* out, const std::string& help,
              const std::string& metavar = "X");
  // Option that may be given several times; each value is appended.
  void repeated(const std::string& name, std::vector<std::string>* out, const std::string& help,
                const std::string& metavar = "VALUE");
  // Positional arguments, in declaration order. A single one is required; a
  // list takes all remaining positionals (at least `min_count`) and must be
  // declared last.
  void positional(const std::string& name, std::string* out, const std::string& help);
  void positional_list(const std::string& name, std::vector<std::string>* out,
                       const std::string& help, int min_count = 0);

  // Parses argv[1..]; on --help prints help() to stdout and exits 0; on error
  // prints "<program>: <message>" and usage() to stderr and exits 2.
  void parse(int argc, const char* const* argv);

  enum class Result { kOk, kHelp, kError };
  // Like parse() but never exits: returns kHelp for --help, kError with the
  // one-line message in *error. args excludes the program name.
  Result try_parse(const std::vector<std::string>& args, std::string* error);

  std::string usage() const;  // "usage: prog [options] INPUT..."
  std::string help() const;   // description, usage and one line per option

 private:
  struct Opt {
    std::string name, help, metavar, default_text;
    bool takes_value = true;
    bool repeated = false;
    std::function<void(const std::string&)> set;  // throws mshape::Error on bad values
  };
  struct Pos {
    std::string name, help;
    bool list = false;
    int min_count = 1;
    std::string* single = nullptr;
    std::vector<std::string>* many = nullptr;
  };
  void add(Opt opt);
  const Opt* find(const std::string& name) const;

  std::string program_, description_;
  std::vector<Opt> options_;
  std::vector<Pos> positionals_;
};

}  // namespace mshape
