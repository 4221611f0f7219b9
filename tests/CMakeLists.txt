find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(magbench_tests
  test_error_model.cpp
  test_calibration.cpp
  test_metrics.cpp
  test_simulator.cpp
  test_solvers.cpp
  test_linear_solvers.cpp
  test_refinement.cpp
  test_compare.cpp
  test_csv.cpp
  test_firmware.cpp
  test_recordings.cpp
  test_cli.cpp
  test_product.cpp
  test_outputs.cpp
  test_exports_apply.cpp
  test_refusals.cpp
)
target_link_libraries(magbench_tests PRIVATE magbench GTest::gtest GTest::gtest_main)
target_compile_options(magbench_tests PRIVATE ${MAGBENCH_WARNINGS})
target_compile_definitions(magbench_tests PRIVATE
  MAGBENCH_EXE="$<TARGET_FILE:magbench_cli>"
  MAGBENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(magbench_tests magbench_cli)
gtest_discover_tests(magbench_tests DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES)
