cmake_minimum_required(VERSION 3.25)
project(MagBench VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(MAGBENCH_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MAGBENCH_BUILD_BENCH "Build the Google Benchmark program" ON)
option(MAGBENCH_UNITY_TESTS "Compile the test suite in unity batches of eight files (tests/CMakeLists.txt)" ON)
option(MAGBENCH_FUZZ "Build the libFuzzer targets of every parser (clang; tests/fuzz)" OFF)

# Every dependency is a Debian 12 package; nothing is downloaded.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)

# Warnings are errors in project code only (dependencies come in as SYSTEM includes).
set(MAGBENCH_WARNINGS -Wall -Wextra -Wpedantic -Werror)

# The World Magnetic Model's coefficients (data/wmm/), compiled into the library: the program, installed or
# not, never reads a data file. Changing a .COF file reconfigures.
file(READ data/wmm/WMM2015.COF MAGBENCH_WMM2015_COF)
file(READ data/wmm/WMM2025.COF MAGBENCH_WMM2025_COF)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS data/wmm/WMM2015.COF data/wmm/WMM2025.COF)
configure_file(models/wmm_data.cpp.in "${CMAKE_CURRENT_BINARY_DIR}/generated/wmm_data.cpp" @ONLY)

# The layers, lowest first: a file includes headers of its own and lower layers only (docs/layering.md, checked
# by scripts/check_layering.sh): models -> io's readers (atomic_file, csv, json_document, subprocess) -> simulate
# -> solvers, alignment -> io/json_io (the report) -> firmware, quality -> compare; cli, bench, python on top.
add_library(magbench
  models/error_model.cpp
  models/instrument_parameters.cpp
  models/statistics.cpp
  models/sphere_regions.cpp
  models/calibration.cpp
  models/metrics.cpp
  models/cramer_rao.cpp
  models/body_frame.cpp
  models/units.cpp
  models/wmm.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/generated/wmm_data.cpp
  simulate/random.cpp
  simulate/scenario.cpp
  simulate/simulator.cpp
  alignment/estimator.cpp
  solvers/options.cpp
  solvers/solver.cpp
  solvers/buffer.cpp
  solvers/working_memory.cpp
  solvers/registry.cpp
  solvers/external.cpp
  io/subprocess.cpp
  solvers/sphere.cpp
  solvers/quadric.cpp
  solvers/moment_pass.cpp
  solvers/moment_kernel.cpp
  solvers/algebraic.cpp
  solvers/merayo.cpp
  solvers/ellipsoid.cpp
  solvers/als.cpp
  solvers/iterative.cpp
  solvers/twostep.cpp
  solvers/refinement.cpp
  solvers/nonlinear.cpp
  solvers/normal_sums.cpp
  solvers/closest_point.cpp
  solvers/ml.cpp
  solvers/robust.cpp
  solvers/ardupilot.cpp
  solvers/ardupilot_fit.cpp
  solvers/ardupilot_inverse.cpp
  solvers/px4.cpp
  solvers/motioncal_magcal.cpp
  solvers/motioncal.cpp
  solvers/streaming.cpp
  io/atomic_file.cpp
  io/csv.cpp
  io/json_document.cpp
  io/json_io.cpp
  firmware/exports.cpp
  firmware/orientation.cpp
  firmware/gates.cpp
  quality/inspect.cpp
  quality/recommend.cpp
  quality/planarity.cpp
  compare/experiment.cpp
  compare/body_frame_trials.cpp
  compare/check.cpp
  compare/recordings.cpp
  compare/recordings_report.cpp
  compare/recordings_shards.cpp
  compare/online.cpp
)
add_library(MagBench::magbench ALIAS magbench)
# PX4's float arithmetic operation by operation: no fused multiply-add (solvers/px4.cpp).
set_source_files_properties(solvers/px4.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# The moment pass gives the same bits on every instruction set it dispatches to: no variant may fuse a
# multiply into an add (solvers/moment_pass.cpp).
set_source_files_properties(solvers/moment_pass.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# The same for the normal equations' lane sums (solvers/normal_sums.cpp): the same bits on every instruction set.
set_source_files_properties(solvers/normal_sums.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# ceres' per-sample arithmetic: its lane-wise square roots become vector instructions (solvers/nonlinear.cpp).
set_source_files_properties(solvers/nonlinear.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-ffp-contract=off")
# The closest-point batch is vectorised across its samples: sqrt without errno (its arguments are sums of
# squares), and no fused multiply-add, so that every build gives the same bits (solvers/closest_point.cpp).
set_source_files_properties(solvers/closest_point.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-ffp-contract=off")
# Every header is included as "magbench/<folder>/<file>.hpp", in the tree as after `cmake --install`, so that
# no generic name (models/types.hpp) reaches a user's include path: in the build tree include/magbench/<folder>
# is a link to the source folder.
foreach(folder alignment compare firmware io models quality simulate solvers)
  file(MAKE_DIRECTORY "${CMAKE_CURRENT_BINARY_DIR}/include/magbench")
  file(CREATE_LINK "${CMAKE_CURRENT_SOURCE_DIR}/${folder}" "${CMAKE_CURRENT_BINARY_DIR}/include/magbench/${folder}" SYMBOLIC)
endforeach()
# The umbrella of the public API (include/magbench/magbench.hpp, docs/api.md), beside them.
file(CREATE_LINK "${CMAKE_CURRENT_SOURCE_DIR}/include/magbench/magbench.hpp"
     "${CMAKE_CURRENT_BINARY_DIR}/include/magbench/magbench.hpp" SYMBOLIC)
target_include_directories(magbench PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:include>)
target_link_libraries(magbench PUBLIC Eigen3::Eigen Ceres::ceres nlohmann_json::nlohmann_json fmt::fmt Threads::Threads)
target_compile_options(magbench PRIVATE ${MAGBENCH_WARNINGS})
# The ArduPilot emulation reproduces the firmware's float arithmetic operation by operation: no fused
# multiply-add may merge two of its roundings (solvers/ardupilot_fit.cpp, ardupilot_inverse.cpp).
set_source_files_properties(solvers/ardupilot_fit.cpp solvers/ardupilot_inverse.cpp PROPERTIES COMPILE_OPTIONS
                            "-ffp-contract=off")

add_executable(magbench_cli cli/main.cpp cli/commands.cpp cli/field_command.cpp cli/imu_columns.cpp cli/inspect_command.cpp
               cli/recommend_command.cpp cli/plot.cpp
               cli/recordings_command.cpp cli/track_command.cpp)
set_target_properties(magbench_cli PROPERTIES OUTPUT_NAME magbench)
target_link_libraries(magbench_cli PRIVATE magbench CLI11::CLI11)
target_include_directories(magbench_cli PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}")  # cli/*.hpp
target_compile_options(magbench_cli PRIVATE ${MAGBENCH_WARNINGS})
# `--plot` runs scripts/report.py from share/magbench beside the program: ../share/magbench when installed
# (bin/magbench), share/magbench in the build tree (build/release/magbench), where it is copied at configure time.
configure_file(scripts/report.py "${CMAKE_CURRENT_BINARY_DIR}/share/magbench/report.py" COPYONLY)
install(FILES scripts/report.py DESTINATION share/magbench)

install(TARGETS magbench magbench_cli EXPORT MagBenchTargets
  ARCHIVE DESTINATION lib LIBRARY DESTINATION lib RUNTIME DESTINATION bin)
# The public API (docs/api.md): these headers and the umbrella include/magbench/magbench.hpp, which includes
# them all, are installed as <prefix>/include/magbench/<folder>/; the others (each solver's own header, the
# normal equations, the buffer, subprocesses, ...) are internals, not installed. A public header includes only
# public ones (ctest Install.PublicHeadersIncludeOnlyPublicHeaders).
set(MAGBENCH_PUBLIC_HEADERS
  alignment/estimator.hpp
  compare/body_frame_trials.hpp compare/experiment.hpp compare/recordings.hpp
  firmware/exports.hpp firmware/gates.hpp firmware/orientation.hpp
  io/csv.hpp io/json_document.hpp io/json_io.hpp
  models/body_frame.hpp models/calibration.hpp models/cramer_rao.hpp models/error_model.hpp models/metrics.hpp
  models/types.hpp models/units.hpp models/wmm.hpp models/instrument_parameters.hpp models/statistics.hpp
  models/sphere_regions.hpp
  quality/inspect.hpp quality/planarity.hpp quality/recommend.hpp
  simulate/scenario.hpp simulate/simulator.hpp
  solvers/options.hpp solvers/quadric.hpp solvers/registry.hpp solvers/solver.hpp solvers/streaming.hpp
  solvers/moment_kernel.hpp
  # Each solver's header: its typed options (docs/options.md), and what those need.
  solvers/als.hpp solvers/ardupilot.hpp solvers/ardupilot_fit.hpp solvers/buffer.hpp solvers/ellipsoid.hpp
  solvers/external.hpp solvers/iterative.hpp solvers/ml.hpp solvers/motioncal.hpp solvers/motioncal_magcal.hpp
  solvers/nonlinear.hpp solvers/px4.hpp solvers/refinement.hpp solvers/robust.hpp solvers/twostep.hpp)
foreach(header IN LISTS MAGBENCH_PUBLIC_HEADERS)
  get_filename_component(folder "${header}" DIRECTORY)
  install(FILES "${header}" DESTINATION "include/magbench/${folder}")
endforeach()
install(FILES include/magbench/magbench.hpp DESTINATION include/magbench)
install(EXPORT MagBenchTargets NAMESPACE MagBench:: DESTINATION lib/cmake/MagBench)
# find_package(MagBench) for other CMake projects, after `cmake --install`.
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/MagBenchConfig.cmake.in "${CMAKE_CURRENT_BINARY_DIR}/MagBenchConfig.cmake"
  INSTALL_DESTINATION lib/cmake/MagBench)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/MagBenchConfigVersion.cmake" COMPATIBILITY SameMajorVersion)
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/MagBenchConfig.cmake" "${CMAKE_CURRENT_BINARY_DIR}/MagBenchConfigVersion.cmake"
  DESTINATION lib/cmake/MagBench)

if(MAGBENCH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MAGBENCH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(MAGBENCH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
# The Python package magbench (python/, docs/python.md): on by default when Debian's pybind11 is found, off
# under a sanitizer (python3 would need the sanitizer's runtime preloaded to import the module).
set(PYBIND11_FINDPYTHON ON)
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)  # Debian's interpreter, the one python3-numpy and python3-pytest serve
endif()
# Python first, not required: pybind11's own search for it would be fatal without python3-dev.
find_package(Python 3.9 COMPONENTS Interpreter Development.Module QUIET)
if(Python_FOUND)
  find_package(pybind11 2.10 CONFIG QUIET)
endif()
if(pybind11_FOUND AND NOT CMAKE_CXX_FLAGS MATCHES "-fsanitize")
  set(MAGBENCH_PYTHON_DEFAULT ON)
else()
  set(MAGBENCH_PYTHON_DEFAULT OFF)
endif()
option(MAGBENCH_PYTHON "Build the Python package magbench (pybind11) into build/<preset>/python" ${MAGBENCH_PYTHON_DEFAULT})
if(MAGBENCH_PYTHON)
  add_subdirectory(python)
endif()
