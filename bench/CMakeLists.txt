find_package(benchmark REQUIRED)
add_executable(magbench_bench bench_main.cpp reference_cases.cpp)
target_link_libraries(magbench_bench PRIVATE magbench benchmark::benchmark)
target_include_directories(magbench_bench PRIVATE "${PROJECT_SOURCE_DIR}")  # tests/*.hpp, cli/*.hpp
target_compile_options(magbench_bench PRIVATE ${MAGBENCH_WARNINGS})
# The reference kernels are built as their file's first line says (-O2 -DNDEBUG -fopenmp-simd), whatever the
# build type, and are not project code: no project warnings on them.
set_source_files_properties(reference_cases.cpp PROPERTIES COMPILE_OPTIONS "-O2;-DNDEBUG;-fopenmp-simd;-w")
