// What every `bench` subcommand does the same way: parse its command line, read the
// machine's load and CPU for the "# machine" line, split a comma-separated number list.
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "core/cli.h"

namespace mshape::bench {

// Parses args into cli. Returns -1 when the subcommand should go on; otherwise the exit
// code it should return at once: 0 after --help (help printed to stdout), 2 after a bad
// command line ("<name>: <error>" and the usage printed to stderr).
int parse_args(mshape::Cli& cli, const std::vector<std::string>& args, const std::string& name);

// The three load averages of /proc/loadavg, "0.52 0.58 0.59" (empty parts on other systems).
std::string load_average();

// The "model name" of /proc/cpuinfo's first processor, or "unknown".
std::string cpu_model();

// p10 / median / p90 by nearest rank, and the mean, of a list of figures (NaN for an empty one).
struct Quantiles {
  double p10 = NAN, median = NAN, mean = NAN, p90 = NAN;
};
Quantiles quantiles(std::vector<double> values);
Quantiles quantiles(const std::vector<float>& values);

// "1,32,256" -> {1, 32, 256}; empty items are skipped. std::stoi's exception on a non-number.
std::vector<int> parse_int_list(const std::string& s);

}  // namespace mshape::bench
