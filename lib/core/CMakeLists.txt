mshape_library(core TORCH
  SOURCES error.cpp
  DEPS spdlog::spdlog Threads::Threads)
