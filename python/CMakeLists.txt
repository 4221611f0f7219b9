# The Python package magbench: python/magbench/*.py beside the compiled _magbench module, laid out as a package
# in ${PROJECT_BINARY_DIR}/python/magbench so that PYTHONPATH=build/release/python finds it from the checkout.
# Installed to ${CMAKE_INSTALL_PREFIX}/${MAGBENCH_PYTHON_INSTALL_DIR}/magbench (docs/python.md).
if(NOT pybind11_FOUND)
  find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 2.10 CONFIG REQUIRED)
endif()

# The static library goes into a shared module: compiled position-independent.
set_target_properties(magbench PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(MAGBENCH_PYTHON_PACKAGE_DIR "${PROJECT_BINARY_DIR}/python/magbench")
pybind11_add_module(_magbench MODULE magbench_module.cpp)
target_link_libraries(_magbench PRIVATE magbench)
target_include_directories(_magbench PRIVATE "${PROJECT_SOURCE_DIR}")  # tests/*.hpp, cli/*.hpp
target_compile_options(_magbench PRIVATE ${MAGBENCH_WARNINGS})
set_target_properties(_magbench PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${MAGBENCH_PYTHON_PACKAGE_DIR}")

# The pure-Python part, copied at configure time (a changed file reconfigures).
set(MAGBENCH_PYTHON_SOURCES magbench/__init__.py magbench/_magcal.py)
foreach(source IN LISTS MAGBENCH_PYTHON_SOURCES)
  configure_file(${source} "${PROJECT_BINARY_DIR}/python/${source}" COPYONLY)
endforeach()

set(MAGBENCH_PYTHON_INSTALL_DIR "lib/python3/dist-packages" CACHE STRING
    "Where cmake --install puts the magbench package, relative to the prefix (Debian's layout)")
install(TARGETS _magbench LIBRARY DESTINATION "${MAGBENCH_PYTHON_INSTALL_DIR}/magbench")
install(FILES ${MAGBENCH_PYTHON_SOURCES} DESTINATION "${MAGBENCH_PYTHON_INSTALL_DIR}/magbench")

if(MAGBENCH_BUILD_TESTS)
  # The pytest suite (python/tests) against the package in the build tree and the program beside it.
  add_test(NAME Python.Pytest
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(Python.Pytest PROPERTIES ENVIRONMENT
                       "PYTHONPATH=${PROJECT_BINARY_DIR}/python;MAGBENCH_EXE=$<TARGET_FILE:magbench_cli>;MAGBENCH_SOURCE_DIR=${PROJECT_SOURCE_DIR};MAGBENCH_BUILD_DIR=${PROJECT_BINARY_DIR};MAGBENCH_CMAKE=${CMAKE_COMMAND};MAGBENCH_PYTHON_INSTALL_DIR=${MAGBENCH_PYTHON_INSTALL_DIR}")
endif()
