find_package(benchmark REQUIRED)
add_executable(magbench_bench bench_main.cpp)
target_link_libraries(magbench_bench PRIVATE magbench benchmark::benchmark)
target_include_directories(magbench_bench PRIVATE "${PROJECT_SOURCE_DIR}")  # tests/*.hpp, cli/*.hpp
target_compile_options(magbench_bench PRIVATE ${MAGBENCH_WARNINGS})
