#pragma once
#include <string>
#include <vector>

// `bench body` subcommand (apps/bench_body.cpp); args exclude "body".
int bench_body_main(const std::vector<std::string>& args);
