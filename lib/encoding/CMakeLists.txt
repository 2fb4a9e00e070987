# encoding: the network's input, the 18-channel proxy (silhouette + 17 COCO
# heatmaps): its parameters (ProxyEncoding, stored in the model file), the
# crop transform and the person-box framing rule, drawing the channels and
# building them from a mask and joints. Below synth (the generator draws its
# training proxies with it), data (datasets), proxy (the detector front end)
# and pipeline; depends on core alone (+ OpenCV for the resampling, ATen for
# stacking a batch).
mshape_library(encoding TORCH
  SOURCES encoding.cpp framing.cpp proxy.cpp
  DEPS mshape::core ${OpenCV_LIBS})
