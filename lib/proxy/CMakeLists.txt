# proxy: the detector front end. A TFJS graph-model executor on LibTorch, the
# embedded detectors (MoveNet keypoints, selfie segmentation) and the files
# front end, all producing the network's 18-channel proxy via encoding/proxy.h.
mshape_library(proxy TORCH
  SOURCES tfjs_loader.cpp tfjs_ops.cpp tfjs_graph.cpp detectors.cpp front_end.cpp
  DEPS mshape::core mshape::io mshape::encoding spdlog::spdlog ${OpenCV_LIBS})
