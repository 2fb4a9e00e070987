#pragma once
#include <string>
#include <vector>

// `bench proxy`: ms per image of the embedded detectors (apps/bench_proxy.cpp).
int bench_proxy_main(const std::vector<std::string>& args);
