# npy_format.cpp is torch-free (the fuzzer builds it alone); npy_tensor.cpp
# converts to and from at::Tensor and does file I/O.
mshape_library(io TORCH
  SOURCES
    npy_format.cpp
    npy_tensor.cpp
    image.cpp
    image_check.cpp
    json_file.cpp
    config.cpp
    plot.cpp
    mesh.cpp
    exif.cpp
  DEPS mshape::core nlohmann_json::nlohmann_json libzip::zip ZLIB::ZLIB JPEG::JPEG yaml-cpp libexif::exif ${OpenCV_LIBS})
