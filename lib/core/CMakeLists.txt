# core: errors, options, filesystem, logging, threads, device, progress,
# random numbers, runtime options and the apps' command line (CLI11 with our conventions). Links torch
# (threads, device, torch generators) but only device.h, runtime.h and
# torch_random.h include (light) torch headers.
mshape_library(core TORCH
  SOURCES error.cpp fs.cpp log.cpp threads.cpp device.cpp progress.cpp random.cpp
          torch_random.cpp runtime.cpp cli.cpp memory.cpp app.cpp
  DEPS spdlog::spdlog CLI11::CLI11 Threads::Threads ${CMAKE_DL_LIBS})
