cmake_minimum_required(VERSION 3.22)
project(rkhs_rl VERSION 0.1.0 LANGUAGES CXX)

# ---- options ---------------------------------------------------------------
option(RKHS_BUILD_TESTS "Build the GoogleTest suite" ON)
option(RKHS_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(RKHS_BUILD_EXPERIMENTS "Build the rkhs command-line program" ON)
option(RKHS_NATIVE "Compile for the build machine's CPU (-march=native)" ON)
option(RKHS_USE_BLAS "Let Eigen call OpenBLAS for GEMM/LU (EIGEN_USE_BLAS/LAPACKE)" OFF)
set(RKHS_SANITIZE "" CACHE STRING "Sanitizers to enable: empty, or address, undefined, address;undefined")

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

include(RkhsWarnings)
include(RkhsSanitizers)

# ---- dependencies (Debian packages only) ------------------------------------
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(UMFPACK REQUIRED)          # cmake/FindUMFPACK.cmake (Debian ships no config)
find_package(OpenMP REQUIRED)
find_package(NLopt REQUIRED)
find_package(box2d REQUIRED)
find_package(Threads REQUIRED)

# Common compile settings for every target of the project.
add_library(rkhs_options INTERFACE)
target_compile_features(rkhs_options INTERFACE cxx_std_20)
rkhs_set_warnings(rkhs_options)
rkhs_set_sanitizers(rkhs_options)
if(RKHS_NATIVE)
  target_compile_options(rkhs_options INTERFACE -march=native)
endif()
# Eigen's asserts stay on in Debug; Release defines NDEBUG through CMake.
target_compile_definitions(rkhs_options INTERFACE EIGEN_DONT_PARALLELIZE_HINT=0)
if(RKHS_USE_BLAS)
  find_package(BLAS REQUIRED)
  find_package(LAPACK REQUIRED)
  target_compile_definitions(rkhs_options INTERFACE EIGEN_USE_BLAS)
  target_link_libraries(rkhs_options INTERFACE BLAS::BLAS LAPACK::LAPACK)
endif()

# ---- rkhs::core --------------------------------------------------------------
file(GLOB RKHS_CORE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(rkhs_core ${RKHS_CORE_SOURCES})
add_library(rkhs::core ALIAS rkhs_core)
target_include_directories(rkhs_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rkhs_core
  PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX rkhs_options
  PRIVATE UMFPACK::UMFPACK)

# ---- rkhs::envs --------------------------------------------------------------
file(GLOB RKHS_ENVS_SOURCES CONFIGURE_DEPENDS envs/*.cpp)
if(RKHS_ENVS_SOURCES)
  add_library(rkhs_envs ${RKHS_ENVS_SOURCES})
  add_library(rkhs::envs ALIAS rkhs_envs)
  target_include_directories(rkhs_envs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(rkhs_envs PUBLIC rkhs_core PRIVATE box2d::box2d)
endif()

# ---- the rkhs program ---------------------------------------------------------
if(RKHS_BUILD_EXPERIMENTS)
  find_package(CLI11 REQUIRED)
  find_package(tomlplusplus REQUIRED)
  find_package(nlohmann_json REQUIRED)
  # The runner and experiment kinds (a library, so tests can drive them), then the program:
  # main.cpp plus one cmd_*.cpp per subcommand (they register themselves).
  file(GLOB RKHS_EXPERIMENT_SOURCES CONFIGURE_DEPENDS experiments/*.cpp)
  file(GLOB RKHS_COMMAND_SOURCES CONFIGURE_DEPENDS experiments/cmd_*.cpp)
  list(REMOVE_ITEM RKHS_EXPERIMENT_SOURCES ${RKHS_COMMAND_SOURCES}
       ${CMAKE_CURRENT_SOURCE_DIR}/experiments/main.cpp)
  add_library(rkhs_experiments STATIC ${RKHS_EXPERIMENT_SOURCES})
  target_include_directories(rkhs_experiments PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/experiments)
  target_link_libraries(rkhs_experiments PUBLIC rkhs_core CLI11::CLI11 tomlplusplus::tomlplusplus
                                                nlohmann_json::nlohmann_json)
  if(TARGET rkhs_envs)
    target_link_libraries(rkhs_experiments PUBLIC rkhs_envs)
  endif()
  target_compile_definitions(rkhs_experiments PUBLIC
    RKHS_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    RKHS_VERSION="${PROJECT_VERSION}")
  add_executable(rkhs experiments/main.cpp ${RKHS_COMMAND_SOURCES})
  target_link_libraries(rkhs PRIVATE rkhs_experiments)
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
