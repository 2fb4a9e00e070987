#pragma once
#include <string>
#include <vector>

// `bench train` subcommand (apps/bench_train.cpp); args exclude "train".
int bench_train_main(const std::vector<std::string>& args);
