# The recording reader under libFuzzer (clang only): `cmake --preset fuzz && cmake --build --preset fuzz`,
# then `build/fuzz/tests/fuzz/fuzz_reader -max_total_time=60 CORPUS_DIR tests/fuzz/corpus`.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "MAGBENCH_FUZZ needs clang (libFuzzer): configure with the fuzz preset")
endif()
add_executable(fuzz_reader fuzz_reader.cpp ${PROJECT_SOURCE_DIR}/io/csv.cpp)
target_include_directories(fuzz_reader PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(fuzz_reader PRIVATE Eigen3::Eigen fmt::fmt)
target_compile_options(fuzz_reader PRIVATE ${MAGBENCH_WARNINGS} -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)
target_link_options(fuzz_reader PRIVATE -fsanitize=fuzzer,address,undefined)
