# refine: test-time refinement of the network's answer against the image's
# own 2D evidence under the predicted distribution as prior (issue #15).
# Below eval's pipeline and the demo, which both use it.
mshape_library(refine TORCH
  SOURCES refine.cpp
  DEPS mshape::core mshape::geometry mshape::body mshape::encoding mshape::model spdlog::spdlog
       ${OpenCV_LIBS})
