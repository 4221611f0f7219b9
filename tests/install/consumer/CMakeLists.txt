# A project outside MagBench that uses it as docs/api.md says: find_package(MagBench) after `cmake --install`.
cmake_minimum_required(VERSION 3.25)
project(MagBenchConsumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(MagBench 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE MagBench::magbench)
