#pragma once
#include <string>
#include <vector>

// `bench synth` subcommand (apps/bench_synth.cpp); args exclude "synth".
int bench_synth_main(const std::vector<std::string>& args);
