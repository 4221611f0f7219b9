# Simulates a recording (or reads one), calibrates it with a named solver and prints the reports, built
# against the installed package (docs/api.md):
#   cmake --install build/release --prefix $HOME/magbench
#   cmake -S examples/calibrate -B build/calibrate -DCMAKE_PREFIX_PATH=$HOME/magbench && cmake --build build/calibrate
#   build/calibrate/calibrate [method] [recording.csv]
# (the ctest Install.CalibrateExample does this, in a scratch prefix).
cmake_minimum_required(VERSION 3.25)
project(MagBenchCalibrate LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(MagBench 0.1 REQUIRED)
add_executable(calibrate main.cpp)
target_link_libraries(calibrate PRIVATE MagBench::magbench)
