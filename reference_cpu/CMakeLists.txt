cmake_minimum_required(VERSION 3.18...3.31)
project(gridbench_ref LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
# Release = -O3 -DNDEBUG. Deliberately no -march=native: timings and results must be portable.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

find_package(Python 3.8 REQUIRED COMPONENTS Interpreter Development.Module)
# nanobind comes from the installed Python package (pip install nanobind).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

# NOMINSIZE: keep -O3 for our code (nanobind would otherwise compile the module with -Os).
nanobind_add_module(gridbench_ref NB_STATIC NOMINSIZE bindings.cpp fill_offsets.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(gridbench_ref PRIVATE -Wall -Wextra)
endif()

install(TARGETS gridbench_ref LIBRARY DESTINATION .)
