# ctest Install.PublicHeadersIncludeOnlyPublicHeaders (cmake -P): in the installed tree, every
# #include "..." of an installed header names an installed header (an internal one is not installed, so a
# public header that included it would not compile for a user), the umbrella magbench/magbench.hpp includes
# every installed header, and the internals named below are absent.
# Variables: PREFIX (as installed by tests/install/install_prefix.cmake).
cmake_minimum_required(VERSION 3.25)  # IN_LIST
set(include_dir "${PREFIX}/include")
file(GLOB_RECURSE headers RELATIVE "${include_dir}" "${include_dir}/*.hpp" "${include_dir}/*.h")
if(NOT "magbench/magbench.hpp" IN_LIST headers)
  message(FATAL_ERROR "the umbrella header magbench/magbench.hpp is not installed in ${include_dir}")
endif()
set(problems "")
foreach(header IN LISTS headers)
  file(STRINGS "${include_dir}/${header}" includes REGEX "^[ \t]*#[ \t]*include[ \t]*\"")
  foreach(line IN LISTS includes)
    string(REGEX REPLACE "^[ \t]*#[ \t]*include[ \t]*\"([^\"]+)\".*" "\\1" included "${line}")
    if(NOT included IN_LIST headers)
      string(APPEND problems "\n  ${header} includes \"${included}\", which is not installed")
    endif()
  endforeach()
endforeach()
file(STRINGS "${include_dir}/magbench/magbench.hpp" umbrella REGEX "^#include \"")
foreach(header IN LISTS headers)
  string(FIND "${umbrella}" "\"${header}\"" position)
  if(NOT header STREQUAL "magbench/magbench.hpp" AND position EQUAL -1)
    string(APPEND problems "\n  magbench/magbench.hpp does not include the installed ${header}")
  endif()
endforeach()
foreach(internal solvers/normal_equations.hpp solvers/algebraic.hpp solvers/sphere.hpp solvers/merayo.hpp
                 io/subprocess.hpp io/atomic_file.hpp simulate/random.hpp compare/check.hpp)
  if(EXISTS "${include_dir}/magbench/${internal}")
    string(APPEND problems "\n  the internal ${internal} is installed")
  endif()
endforeach()
if(problems)
  message(FATAL_ERROR "installed headers:${problems}")
endif()
list(LENGTH headers count)
message(STATUS "${count} installed headers include only installed headers")
