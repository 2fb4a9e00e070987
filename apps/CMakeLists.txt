# Thin executables: parse arguments, load config, call the library.
# Runtime apps (train, eval, demo, export_model) link runtime libraries only;
# the tools (build_body_model, render_body_pictures, synth_preview,
# make_samples, bench) may also link the tooling targets mshape::bodybuild
# (the open-model builder) and mshape::testing (fixtures, figure body).
mshape_app(build_body_model SOURCES build_body_model.cpp DEPS mshape::bodybuild)
mshape_app(render_body_pictures SOURCES render_body_pictures.cpp DEPS mshape::bodybuild mshape::render)
mshape_app(synth_preview SOURCES synth_preview.cpp DEPS mshape::pipeline mshape::testing)
mshape_app(train SOURCES train.cpp DEPS mshape::pipeline)
mshape_app(bench SOURCES bench.cpp bench_common.cpp bench_body.cpp bench_synth.cpp bench_train.cpp bench_proxy.cpp bench_demo.cpp bench_keypoints.cpp bench_masks.cpp bench_renders.cpp
    bench_body_layer.cpp bench_detectors.cpp
  DEPS mshape::body mshape::synth mshape::pipeline mshape::proxy mshape::demo_session mshape::testing)
mshape_app(demo SOURCES demo.cpp DEPS mshape::demo_session)
mshape_app(make_samples SOURCES make_samples.cpp DEPS mshape::demo mshape::data mshape::bodybuild mshape::testing)
mshape_app(eval SOURCES eval.cpp DEPS mshape::pipeline)
mshape_app(export_model SOURCES export_model.cpp DEPS mshape::pipeline)
