# Thin executables: parse arguments, load config, call the library.
mshape_app(build_body_model SOURCES build_body_model.cpp DEPS mshape::body)
mshape_app(render_body_pictures SOURCES render_body_pictures.cpp DEPS mshape::body mshape::render)
mshape_app(synth_preview SOURCES synth_preview.cpp DEPS mshape::synth mshape::io)
mshape_app(train SOURCES train.cpp DEPS mshape::pipeline)
mshape_app(bench SOURCES bench.cpp bench_body.cpp bench_synth.cpp bench_train.cpp bench_proxy.cpp bench_demo.cpp
  DEPS mshape::body mshape::synth mshape::pipeline mshape::proxy mshape::demo_session)
mshape_app(demo SOURCES demo.cpp DEPS mshape::demo_session)
mshape_app(make_samples SOURCES make_samples.cpp DEPS mshape::demo mshape::data)
mshape_app(eval SOURCES eval.cpp DEPS mshape::pipeline)
mshape_app(export_model SOURCES export_model.cpp DEPS mshape::pipeline)
