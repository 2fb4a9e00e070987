#include "bench_common.h"

#include <algorithm>
#include <cstdio>
#include <fstream>

namespace mshape::bench {

int parse_args(mshape::Cli& cli, const std::vector<std::string>& args, const std::string& name) {
  std::string err;
  const auto r = cli.try_parse(args, &err);
  if (r == mshape::Cli::Result::kHelp) {
    std::printf("%s", cli.help().c_str());
    return 0;
  }
  if (r == mshape::Cli::Result::kError) {
    std::fprintf(stderr, "%s: %s\n%s", name.c_str(), err.c_str(), cli.usage().c_str());
    return 2;
  }
  return -1;
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) {
      const auto p = line.find(':');
      return p == std::string::npos ? line : line.substr(p + 2);
    }
  return "unknown";
}

std::vector<int> parse_int_list(const std::string& s) {
  std::vector<int> v;
  size_t pos = 0;
  while (pos <= s.size()) {
    size_t e = s.find(',', pos);
    if (e == std::string::npos) e = s.size();
    if (e > pos) v.push_back(std::stoi(s.substr(pos, e - pos)));
    pos = e + 1;
  }
  return v;
}

Quantiles quantiles(std::vector<double> v) {
  Quantiles q;
  if (v.empty()) return q;
  std::sort(v.begin(), v.end());
  auto at = [&](double f) { return v[size_t(f * double(v.size() - 1) + 0.5)]; };
  q.p10 = at(0.1);
  q.median = at(0.5);
  q.p90 = at(0.9);
  double sum = 0;
  for (double x : v) sum += x;
  q.mean = sum / double(v.size());
  return q;
}

Quantiles quantiles(const std::vector<float>& v) {
  return quantiles(std::vector<double>(v.begin(), v.end()));
}

}  // namespace mshape::bench
