# Thin executables: parse arguments, load config, call the library.
mshape_app(bench SOURCES bench.cpp bench_body.cpp DEPS mshape::body)
