# The Install.* ctests (cmake -P) other than Install.Prefix: a project outside MagBench configured with
# find_package(MagBench) against the prefix Install.Prefix installed (tests/install/install_prefix.cmake),
# built and run; it must exit 0.
# Variables: PREFIX, WORK_DIR, CXX, CXX_FLAGS, LINKER_FLAGS, BUILD_TYPE, and
#   CONSUMER_DIR   the project (its CMakeLists.txt), and EXECUTABLE its program (default "consumer"); or
#   README         a README.md whose first ```cpp block is the program: built alone, by a CMakeLists.txt
#                  written here, as a reader would copy it;
#   CHECK_DEPENDENCIES  also check that MagBenchConfig.cmake finds the package of every imported target the
#                  exported library links (a dependency found only because another package's config happens
#                  to find it breaks when that package changes).
if(NOT EXECUTABLE)
  set(EXECUTABLE consumer)
endif()
file(REMOVE_RECURSE "${WORK_DIR}")

if(CHECK_DEPENDENCIES)
  set(config_dir "${PREFIX}/lib/cmake/MagBench")
  file(READ "${config_dir}/MagBenchConfig.cmake" config)
  file(GLOB targets_files "${config_dir}/MagBenchTargets*.cmake")
  set(links "")
  foreach(f IN LISTS targets_files)
    file(STRINGS "${f}" lines REGEX "INTERFACE_LINK_LIBRARIES")
    string(APPEND links "${lines};")
  endforeach()
  string(REGEX MATCHALL "[A-Za-z0-9_]+::" namespaces "${links}")
  list(REMOVE_DUPLICATES namespaces)
  list(REMOVE_ITEM namespaces "MagBench::")
  if(NOT namespaces)
    message(FATAL_ERROR "no imported targets found in the link interface of ${targets_files}")
  endif()
  foreach(ns IN LISTS namespaces)
    string(REPLACE "::" "" package "${ns}")
    if(NOT config MATCHES "find_dependency\\(${package}[ )]")
      message(FATAL_ERROR "MagBenchConfig.cmake links ${ns}* but has no find_dependency(${package})")
    endif()
  endforeach()
  message(STATUS "find_dependency for every linked package: ${namespaces}")
endif()

if(README)
  file(READ "${README}" text)
  string(FIND "${text}" "```cpp\n" start)
  if(start EQUAL -1)
    message(FATAL_ERROR "${README} has no ```cpp block")
  endif()
  math(EXPR start "${start} + 7")
  string(SUBSTRING "${text}" ${start} -1 text)
  string(FIND "${text}" "\n```" end)
  if(end EQUAL -1)
    message(FATAL_ERROR "${README}: the first ```cpp block does not end")
  endif()
  math(EXPR end "${end} + 1")
  string(SUBSTRING "${text}" 0 ${end} program)
  set(CONSUMER_DIR "${WORK_DIR}/source")
  file(WRITE "${CONSUMER_DIR}/main.cpp" "${program}")
  file(WRITE "${CONSUMER_DIR}/CMakeLists.txt"
       "cmake_minimum_required(VERSION 3.25)\nproject(ReadmeExample LANGUAGES CXX)\nset(CMAKE_CXX_STANDARD 20)\n"
       "find_package(MagBench REQUIRED)\nadd_executable(${EXECUTABLE} main.cpp)\n"
       "target_link_libraries(${EXECUTABLE} PRIVATE MagBench::magbench)\n")
endif()

execute_process(COMMAND "${CMAKE_COMMAND}" -S "${CONSUMER_DIR}" -B "${WORK_DIR}/build" -G Ninja
                        "-DCMAKE_PREFIX_PATH=${PREFIX}" "-DCMAKE_CXX_COMPILER=${CXX}" "-DCMAKE_BUILD_TYPE=${BUILD_TYPE}"
                        "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}"
                RESULT_VARIABLE failed)
if(failed)
  message(FATAL_ERROR "configuring ${CONSUMER_DIR} with find_package(MagBench) failed")
endif()
execute_process(COMMAND "${CMAKE_COMMAND}" --build "${WORK_DIR}/build" RESULT_VARIABLE failed)
if(failed)
  message(FATAL_ERROR "building ${CONSUMER_DIR} against ${PREFIX} failed")
endif()
execute_process(COMMAND "${WORK_DIR}/build/${EXECUTABLE}" RESULT_VARIABLE failed)
if(failed)
  message(FATAL_ERROR "${EXECUTABLE} (${CONSUMER_DIR}) failed (exit ${failed})")
endif()
file(REMOVE_RECURSE "${WORK_DIR}")
