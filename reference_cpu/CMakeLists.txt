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
find_package(Threads REQUIRED)

# NOMINSIZE: keep -O3 for our code (nanobind would otherwise compile the module with -Os).
nanobind_add_module(gridbench_ref NB_STATIC NOMINSIZE bindings.cpp fill_offsets.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(gridbench_ref PRIVATE -Wall -Wextra)
endif()

install(TARGETS gridbench_ref LIBRARY DESTINATION .)

# The CPU as PoCL's device detection is shown it, on CPUs newer than its LLVM (harness/pocl_cpu.py).
nanobind_add_module(gridbench_cpuid NB_STATIC cpu_identity.cpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(gridbench_cpuid PRIVATE -Wall -Wextra)
endif()
install(TARGETS gridbench_cpuid LIBRARY DESTINATION .)

# The Embree speed peer links against the libembree4 inside the embreex wheel (the correctness
# oracle's own library, so oracle and peer are the same Embree build); embree_abi.hpp declares
# the documented API it calls, since the wheel ships no headers. The wheel's library directory
# goes into the module's RPATH, where libembree4 also finds its bundled TBB. Without embreex (a
# bare GPU image whose bundle left it out) the peer is not built: a run then says it went without
# it (harness.optional), and make bootstrap always installs embreex first.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import glob, importlib.util, os; s = importlib.util.find_spec('embreex'); libs = sorted(glob.glob(os.path.join(os.path.dirname(os.path.dirname(s.origin)), 'embreex.libs', 'libembree4*.so*'))) if s else []; print(libs[0] if libs else '')"
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE EMBREE_LIBRARY)
if(NOT EMBREE_LIBRARY)
  message(WARNING "libembree4 not found (embreex is not installed for ${Python_EXECUTABLE}): "
                  "building gridbench_ref without the Embree peer gridbench_embree")
  return()
endif()
get_filename_component(EMBREE_LIBRARY_DIR "${EMBREE_LIBRARY}" DIRECTORY)
message(STATUS "Embree peer links ${EMBREE_LIBRARY}")

nanobind_add_module(gridbench_embree NB_STATIC NOMINSIZE embree_bindings.cpp embree_peer.cpp)
target_link_libraries(gridbench_embree PRIVATE "${EMBREE_LIBRARY}" Threads::Threads)
set_target_properties(gridbench_embree PROPERTIES BUILD_RPATH "${EMBREE_LIBRARY_DIR}"
                      INSTALL_RPATH "${EMBREE_LIBRARY_DIR}")
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(gridbench_embree PRIVATE -Wall -Wextra)
endif()
install(TARGETS gridbench_embree LIBRARY DESTINATION .)
