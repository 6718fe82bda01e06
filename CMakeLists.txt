cmake_minimum_required(VERSION 3.22)
project(rkhs_rl VERSION 0.1.0 LANGUAGES CXX)

# ---- options ---------------------------------------------------------------
option(RKHS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(RKHS_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(RKHS_BUILD_EXPERIMENTS "Build the rkhs command-line program" ON)
option(RKHS_NATIVE "Compile for the build machine's CPU (-march=native)" ON)
option(RKHS_USE_BLAS "Let Eigen call OpenBLAS for GEMM/LU (EIGEN_USE_BLAS/LAPACKE)" OFF)
set(RKHS_SANITIZE "" CACHE STRING "Sanitizers to enable: empty, or address, undefined, address;undefined")
# The Python module `rkhs` (python/): ON when pybind11 (Debian pybind11-dev) is found.
# Debian's interpreter (the one python3-numpy belongs to), not a pyenv/venv python3 on PATH.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.10 CONFIG QUIET)
option(RKHS_BUILD_PYTHON "Build the Python module rkhs (pybind11)" ${pybind11_FOUND})
option(RKHS_FUZZ "Build the libFuzzer targets fuzz/fuzz_{csv,json,toml} (clang++ only)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

include(RkhsWarnings)
include(RkhsUnity)          # RKHS_UNITY_BUILD, rkhs_unity_build()
include(RkhsSanitizers)
if(RKHS_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "RKHS_FUZZ needs clang++ (libFuzzer): -DCMAKE_CXX_COMPILER=clang++")
  endif()
  # Coverage instrumentation everywhere; the fuzz targets link libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- dependencies (Debian packages only) ------------------------------------
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(UMFPACK REQUIRED)          # cmake/FindUMFPACK.cmake (Debian ships no config)
find_package(OpenMP REQUIRED)
find_package(NLopt REQUIRED)
find_package(box2d REQUIRED)
find_package(Threads REQUIRED)
# MPI (Debian's libopenmpi-dev): `mpirun -np R rkhs fit-q --solver nystrom` spreads the fit over
# R ranks (docs/design.md §9). Without it everything builds and runs on one process as before.
find_package(MPI COMPONENTS CXX QUIET)
option(RKHS_WITH_MPI "Distributed fits under mpirun (ON when an MPI C++ library is found)"
       ${MPI_CXX_FOUND})
if(RKHS_WITH_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "RKHS_WITH_MPI=ON but no MPI for C++ was found (Debian: libopenmpi-dev)")
endif()

include(RkhsModules)
if(RKHS_BUILD_EXPERIMENTS)
  find_package(CLI11 REQUIRED)
  find_package(tomlplusplus REQUIRED)
endif()
find_package(nlohmann_json REQUIRED)   # tabular JSON (always), the program's outputs

# What every consumer of an rkhs library must compile with to be ABI compatible: C++20 and one
# Eigen alignment. Eigen's alignment of fixed-size members and heap blocks otherwise follows
# the instruction set (16 bytes for SSE, 32 for AVX, 64 for AVX-512), so a library built with
# -march=native and a consumer built without it (a Python module, an installed package) would
# disagree on struct layouts. 64 is what AVX-512 uses anyway: native builds do not change.
add_library(rkhs_abi INTERFACE)
target_compile_features(rkhs_abi INTERFACE cxx_std_20)
target_compile_definitions(rkhs_abi INTERFACE EIGEN_MAX_ALIGN_BYTES=64 EIGEN_MAX_STATIC_ALIGN_BYTES=64)
rkhs_set_sanitizers(rkhs_abi)   # a sanitized library needs sanitized consumers (link flags)

# Settings of the project's own targets only (PRIVATE everywhere): warnings, -march=native.
add_library(rkhs_private_options INTERFACE)
rkhs_set_warnings(rkhs_private_options)
# The modules are position-independent (for shared builds and the Python module); without this
# flag -fPIC keeps GCC from inlining exported functions into their callers within a library,
# which costs speed and, through FMA contraction, changes results in the last bit.
target_compile_options(rkhs_private_options INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-fno-semantic-interposition>)
if(RKHS_NATIVE)
  target_compile_options(rkhs_private_options INTERFACE -march=native)
endif()
if(RKHS_USE_BLAS)
  find_package(BLAS REQUIRED)
  find_package(LAPACK REQUIRED)
  target_compile_definitions(rkhs_abi INTERFACE EIGEN_USE_BLAS)
  target_link_libraries(rkhs_abi INTERFACE BLAS::BLAS LAPACK::LAPACK)
endif()

# ---- the library modules (src/modules.txt, src/CMakeLists.txt) ---------------------------------
add_subdirectory(src)

# ---- shared test fixtures (tests and benchmarks; the rkhs program links none of it) ------------
add_subdirectory(tests/testing)

# ---- the rkhs program: main.cpp plus one cmd_*.cpp per subcommand (they register themselves) ---
if(RKHS_BUILD_EXPERIMENTS)
  add_executable(rkhs experiments/main.cpp experiments/cmd_demo_eval.cpp experiments/cmd_env.cpp
                      experiments/cmd_fit_q.cpp experiments/cmd_irl.cpp experiments/cmd_run.cpp
                      experiments/cmd_eval.cpp)
  target_include_directories(rkhs PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/experiments)
  target_link_libraries(rkhs PRIVATE rkhs_experiments rkhs_private_options)
  rkhs_unity_build(rkhs)
  include(GNUInstallDirs)
  install(TARGETS rkhs RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})   # `cmake --install`: PREFIX/bin/rkhs
endif()

# ---- the Python bindings: build/python/rkhs (PYTHONPATH=build/python) -------------------------
if(RKHS_BUILD_PYTHON)
  if(NOT RKHS_BUILD_EXPERIMENTS)
    message(FATAL_ERROR "RKHS_BUILD_PYTHON needs RKHS_BUILD_EXPERIMENTS (rkhs.sweep)")
  endif()
  add_subdirectory(python)
endif()

# ---- fuzz harness: the readers of untrusted bytes (libFuzzer targets with RKHS_FUZZ=ON) -------
if(RKHS_BUILD_EXPERIMENTS)
  add_subdirectory(fuzz)
endif()

# ---- tests ----------------------------------------------------------------------
if(RKHS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# ---- benchmarks ---------------------------------------------------------------------
if(RKHS_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
