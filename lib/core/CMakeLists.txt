mshape_library(core TORCH
  SOURCES error.cpp fs.cpp
  DEPS spdlog::spdlog Threads::Threads)
