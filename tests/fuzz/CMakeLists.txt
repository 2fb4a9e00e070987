# libFuzzer targets (configure with CC=clang CXX=clang++ -DMSHAPE_FUZZ=ON).
# ASan+UBSan come from cmake/mshape.cmake; the parser is compiled straight from
# its torch-free source so the target needs neither libtorch nor the PCH.
# libzip (the zip container) is the system library, not instrumented: the
# fuzzer targets our npy header parser and npz layer.
add_executable(fuzz_npy fuzz_npy.cpp ${PROJECT_SOURCE_DIR}/lib/io/npy_format.cpp)
target_include_directories(fuzz_npy PRIVATE ${PROJECT_SOURCE_DIR}/lib)
target_link_libraries(fuzz_npy PRIVATE libzip::zip)
target_compile_options(fuzz_npy PRIVATE ${MSHAPE_WARNINGS} -g -fsanitize=fuzzer)
target_link_options(fuzz_npy PRIVATE -fsanitize=fuzzer)
