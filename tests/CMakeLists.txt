find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(magbench_tests
  test_alignment.cpp
  test_alignment_experiment.cpp
  test_als.cpp
  test_ardupilot.cpp
  test_atomic_file.cpp
  test_calibration.cpp
  test_check.cpp
  test_cli.cpp
  test_cli_field.cpp
  test_cli_outputs.cpp
  test_cli_recommend.cpp
  test_cli_refusals.cpp
  test_closest_point.cpp
  test_cramer_rao.cpp
  test_csv.cpp
  test_ellipsoid.cpp
  test_embedded.cpp
  test_error_model.cpp
  test_experiment.cpp
  test_exports_apply.cpp
  test_external.cpp
  test_firmware.cpp
  test_firmware_compare.cpp
  test_gyro_constraint.cpp
  test_imu_sim.cpp
  test_iterative.cpp
  test_memory.cpp
  test_merayo.cpp
  test_moment_pass.cpp
  test_metrics.cpp
  test_ml.cpp
  test_motioncal.cpp
  test_mount_emit.cpp
  test_nonlinear.cpp
  test_options.cpp
  test_orientation.cpp
  test_px4.cpp
  test_quadric.cpp
  test_random.cpp
  test_recommend.cpp
  test_recordings.cpp
  test_recordings_experiment.cpp
  test_refinement.cpp
  test_robust.cpp
  test_registry.cpp
  test_scenario.cpp
  test_simulator.cpp
  test_solver.cpp
  test_sphere.cpp
  test_statistics.cpp
  test_track.cpp
  test_twostep.cpp
  test_wmm.cpp
)
target_link_libraries(magbench_tests PRIVATE magbench GTest::gtest GTest::gtest_main)
# The suite's files compiled eight to a unit: each unit parses GoogleTest, Eigen, nlohmann-json and the library's
# headers once, not eight times (about a fifth of the CPU time of one file each; CI builds the suite twice).
# -DMAGBENCH_UNITY_TESTS=OFF compiles every file alone, as it must also compile (each includes what it uses).
if(MAGBENCH_UNITY_TESTS)
  set_target_properties(magbench_tests PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
endif()
target_include_directories(magbench_tests PRIVATE "${PROJECT_SOURCE_DIR}")  # tests/*.hpp, cli/*.hpp
target_compile_options(magbench_tests PRIVATE ${MAGBENCH_WARNINGS})
target_compile_definitions(magbench_tests PRIVATE
  MAGBENCH_EXE="$<TARGET_FILE:magbench_cli>"
  MAGBENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(magbench_tests magbench_cli)
gtest_discover_tests(magbench_tests DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES)

# The allocations of a solve, counted by a replaced global operator new: an executable of its own, since the
# replacement is global (test_solve_allocations.cpp).
add_executable(magbench_allocation_tests test_solve_allocations.cpp)
target_link_libraries(magbench_allocation_tests PRIVATE magbench GTest::gtest GTest::gtest_main)
target_include_directories(magbench_allocation_tests PRIVATE "${PROJECT_SOURCE_DIR}")
target_compile_options(magbench_allocation_tests PRIVATE ${MAGBENCH_WARNINGS})
gtest_discover_tests(magbench_allocation_tests DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES)

# The tests below run scripts and other builds around the library and the CLI: the installed package built
# against by other projects, and the sweep recipes. The release build runs them; under a sanitizer they would
# rebuild the same consumers with the sanitizers' flags and time the same scripts again, for nothing the
# sanitized unit tests do not already cover.
if(NOT CMAKE_CXX_FLAGS MATCHES "-fsanitize")
  # The installed package (tests/install/): Install.Prefix runs `cmake --install` once into a scratch prefix; the
  # others build a project of their own against it with find_package(MagBench) and run it.
  set(MAGBENCH_TEST_PREFIX "${CMAKE_CURRENT_BINARY_DIR}/install_prefix")
  add_test(NAME Install.Prefix
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DPREFIX=${MAGBENCH_TEST_PREFIX}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install/install_prefix.cmake)
  set_tests_properties(Install.Prefix PROPERTIES FIXTURES_SETUP MagBenchPrefix)
  add_test(NAME Install.PublicHeadersIncludeOnlyPublicHeaders
           COMMAND ${CMAKE_COMMAND} -DPREFIX=${MAGBENCH_TEST_PREFIX} -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_headers.cmake)
  set(install_check_args -DPREFIX=${MAGBENCH_TEST_PREFIX} -DCXX=${CMAKE_CXX_COMPILER} "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}"
      "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}" -DBUILD_TYPE=${CMAKE_BUILD_TYPE})
  # tests/install/consumer includes only magbench/magbench.hpp: the umbrella compiles where the internals are absent.
  add_test(NAME Install.FindPackageFindsEveryDependency
           COMMAND ${CMAKE_COMMAND} ${install_check_args} -DCHECK_DEPENDENCIES=ON
                   -DCONSUMER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install/consumer -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_check
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
  # examples/register_solver: a solver of the user's own, registered, found and compared (solvers/registry.hpp).
  add_test(NAME Install.RegisterSolverExample
           COMMAND ${CMAKE_COMMAND} ${install_check_args} -DCONSUMER_DIR=${PROJECT_SOURCE_DIR}/examples/register_solver
                   -DEXECUTABLE=register_solver -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/register_solver_check
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
  # examples/calibrate: simulate, calibrate with a named solver, print the reports.
  add_test(NAME Install.CalibrateExample
           COMMAND ${CMAKE_COMMAND} ${install_check_args} -DCONSUMER_DIR=${PROJECT_SOURCE_DIR}/examples/calibrate
                   -DEXECUTABLE=calibrate -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/calibrate_check
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
  # The README's first ```cpp block, copied as a reader would into a project of its own.
  add_test(NAME Install.ReadmeCppExample
           COMMAND ${CMAKE_COMMAND} ${install_check_args} -DREADME=${PROJECT_SOURCE_DIR}/README.md -DEXECUTABLE=readme_example
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/readme_check -P ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.cmake)
  set_tests_properties(Install.PublicHeadersIncludeOnlyPublicHeaders Install.FindPackageFindsEveryDependency
                       Install.RegisterSolverExample Install.CalibrateExample Install.ReadmeCppExample
                       PROPERTIES FIXTURES_REQUIRED MagBenchPrefix)

  # The GNU Parallel sweep recipe of docs/sweeps.md, run as a user runs it: the merged output must hold the
  # unsharded bytes. scripts/setup.sh test installs GNU Parallel; without it the test fails, saying so.
  add_test(NAME SweepParallel.ShardsMergeIntoTheUnshardedBytes COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/test_sweep_parallel.sh)
  set_tests_properties(SweepParallel.ShardsMergeIntoTheUnshardedBytes
                       PROPERTIES ENVIRONMENT "MAGBENCH=$<TARGET_FILE:magbench_cli>" TIMEOUT 180)
  # The Slurm recipe on a one-node cluster that scripts/slurm/check_single_node.sh starts and stops itself (docs/sweeps.md):
  # a job array of shards and the dependent merge give the unsharded bytes. scripts/setup.sh test installs Slurm and
  # munge; without them the check exits 77, which ctest reports as a skip.
  add_test(NAME SlurmArray.ShardsMergeIntoTheUnshardedBytes COMMAND ${PROJECT_SOURCE_DIR}/scripts/slurm/check_single_node.sh)
  set_tests_properties(SlurmArray.ShardsMergeIntoTheUnshardedBytes
                       PROPERTIES ENVIRONMENT "MAGBENCH=$<TARGET_FILE:magbench_cli>" TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()
