mshape_library(render
  SOURCES rasterizer.cpp shading.cpp image_io.cpp
  DEPS mshape::core ${OpenCV_LIBS} Threads::Threads)
