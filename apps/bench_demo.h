#pragma once
#include <string>
#include <vector>

// `bench demo` subcommand (apps/bench_demo.cpp); args exclude "demo".
int bench_demo_main(const std::vector<std::string>& args);
