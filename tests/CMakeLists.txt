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
  test_statistics.cpp
  test_compare.cpp
  test_csv.cpp
  test_firmware.cpp
  test_recordings.cpp
  test_cli.cpp
  test_product.cpp
  test_outputs.cpp
  test_exports_apply.cpp
  test_refusals.cpp
  test_memory.cpp
  test_orientation.cpp
  test_ardupilot.cpp
  test_px4.cpp
  test_motioncal.cpp
  test_wmm.cpp
  test_field.cpp
  test_embedded.cpp
  test_alignment.cpp
  test_imu_sim.cpp
  test_firmware_compare.cpp
  test_recordings_experiment.cpp
  test_mount_emit.cpp
  test_alignment_experiment.cpp
  test_gyro_constraint.cpp
  test_track.cpp
  test_external.cpp
)
target_link_libraries(magbench_tests PRIVATE magbench GTest::gtest GTest::gtest_main)
target_include_directories(magbench_tests PRIVATE "${PROJECT_SOURCE_DIR}")  # tests/*.hpp, cli/*.hpp
target_compile_options(magbench_tests PRIVATE ${MAGBENCH_WARNINGS})
target_compile_definitions(magbench_tests PRIVATE
  MAGBENCH_EXE="$<TARGET_FILE:magbench_cli>"
  MAGBENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(magbench_tests magbench_cli)
gtest_discover_tests(magbench_tests DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES)

# The installed package: find_package(MagBench) from another project (tests/install/check_install.cmake).
add_test(NAME Install.FindPackageFindsEveryDependency
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DCONSUMER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install/consumer
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_check -DCXX=${CMAKE_CXX_COMPILER}
                 "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}" "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}" -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
# examples/register_solver against the installed package: a solver of the user's own, registered, found and
# compared (solvers/registry.hpp: register_solver).
add_test(NAME Install.RegisterSolverExample
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DCONSUMER_DIR=${PROJECT_SOURCE_DIR}/examples/register_solver
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/register_solver_check -DEXECUTABLE=register_solver -DCXX=${CMAKE_CXX_COMPILER}
                 "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}" "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}" -DBUILD_TYPE=${CMAKE_BUILD_TYPE}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
