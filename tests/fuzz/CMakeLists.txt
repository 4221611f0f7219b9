# libFuzzer targets, one per input the program parses (clang only; the fuzz preset builds the library with
# ASan, UBSan and libFuzzer's coverage instrumentation):
#   fuzz_reader       recordings (CSV and whitespace tables)
#   fuzz_scenario     scenario JSON with a --set assignment (first line)
#   fuzz_experiment   experiment JSON
#   fuzz_calibration  what `apply` reads: calibration JSON and every export format
#   fuzz_baseline     the regression gate's baseline
#   fuzz_shard        a shard's trials.json, as `merge` reads it
# `cmake --preset fuzz && cmake --build --preset fuzz`, then e.g.
# `build/fuzz/tests/fuzz/fuzz_scenario -max_total_time=20 NEW_CORPUS_DIR tests/fuzz/corpus/scenario`
# (.ci/run runs each). Inputs that found a defect, once refused, stay in the seed corpus as finding_*.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "MAGBENCH_FUZZ needs clang (libFuzzer): configure with the fuzz preset")
endif()
foreach(target reader scenario experiment calibration baseline shard)
  add_executable(fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(fuzz_${target} PRIVATE magbench)
  target_include_directories(fuzz_${target} PRIVATE "${PROJECT_SOURCE_DIR}")  # tests/*.hpp, cli/*.hpp
  target_compile_definitions(fuzz_${target} PRIVATE MAGBENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_compile_options(fuzz_${target} PRIVATE ${MAGBENCH_WARNINGS} -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
