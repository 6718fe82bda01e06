find_package(GTest REQUIRED)
include(GoogleTest)
# Tests by module: every tests/<m>/*_test.cpp is compiled into ONE executable <m>_tests (the
# statistical learning tests, *_slow_test.cpp, into <m>_slow_tests, whose tests carry the CTest
# label "slow" and are excluded from the default run `ctest -LE slow`), linked to its module
# rkhs_<m> and the shared fixtures (tests/testing) only. A new test file needs no line here.
# CTest names carry the executable as prefix ("eval_tests.FixedPointKrr.DenseLuMatchesClosedForm").
# One executable per module instead of one per file, and one precompiled header (GoogleTest,
# Eigen, the standard library) shared by all of them, are most of what keeps the test build
# short (docs/developer_guide.md, "Build time").
set(RKHS_TEST_PCH_HEADERS <gtest/gtest.h> <Eigen/Dense> <Eigen/Sparse> <nlohmann/json.hpp> <algorithm> <cmath>
                          <filesystem> <fstream> <functional> <map> <memory> <random> <sstream>
                          <string> <vector>)
function(rkhs_add_module_tests module)
  file(GLOB files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*_test.cpp)
  set(fast_files "")
  set(slow_files "")
  foreach(f IN LISTS files)
    if(f MATCHES "_slow_test\\.cpp$")
      list(APPEND slow_files ${f})
    else()
      list(APPEND fast_files ${f})
    endif()
  endforeach()
  foreach(kind IN ITEMS fast slow)
    if(NOT ${kind}_files)
      continue()
    endif()
    if(kind STREQUAL "fast")
      set(name ${module}_tests)
    else()
      set(name ${module}_slow_tests)
    endif()
    add_executable(${name} ${${kind}_files})
    rkhs_unity_build(${name})
    # OpenMP on every test executable: most modules carry -fopenmp, and a precompiled header
    # is only used by compilations with the same _OPENMP setting.
    target_link_libraries(${name} PRIVATE rkhs_${module} rkhs_testing rkhs_private_options
                                          GTest::gtest GTest::gtest_main OpenMP::OpenMP_CXX
                                          nlohmann_json::nlohmann_json)
    target_compile_definitions(${name} PRIVATE RKHS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                               RKHS_BINARY_DIR="${PROJECT_BINARY_DIR}")
    # The test code itself (references, assertions) at -O1: a quarter less compile time than the
    # Release -O3; the code under test is the library's, compiled as shipped.
    target_compile_options(${name} PRIVATE $<$<CONFIG:Release>:-O1>)
    # One precompiled header for every test executable: compiled once (the first), reused.
    get_property(pch_target GLOBAL PROPERTY RKHS_TEST_PCH_TARGET)
    if(pch_target)
      target_precompile_headers(${name} REUSE_FROM ${pch_target})
    else()
      target_precompile_headers(${name} PRIVATE ${RKHS_TEST_PCH_HEADERS})
      set_property(GLOBAL PROPERTY RKHS_TEST_PCH_TARGET ${name})
    endif()
    if(kind STREQUAL "slow")
      gtest_discover_tests(${name} TEST_PREFIX "${name}." PROPERTIES LABELS slow
                           DISCOVERY_TIMEOUT 60)
    else()
      gtest_discover_tests(${name} TEST_PREFIX "${name}." DISCOVERY_TIMEOUT 60)
    endif()
  endforeach()
endfunction()

# COST (below, on the longest non-GoogleTest tests: packaging_pip, slurm_sweep,
# configure_without_mpi): CTest starts the costliest tests first, and a fresh build has no
# measured costs yet (build/Testing/Temporary/CTestCostData.txt), so without it they started
# last and ran alone at the end of `ctest -j2`.
rkhs_add_module_tests(base)
rkhs_add_module_tests(kernels)
rkhs_add_module_tests(eval)
rkhs_add_module_tests(rl)
rkhs_add_module_tests(envs)
rkhs_add_module_tests(tabular)
rkhs_add_module_tests(reference)
rkhs_add_module_tests(irl)
rkhs_add_module_tests(policy)
rkhs_add_module_tests(search)
# The Nystrom preconditioner's Woodbury apply is checked against a dense inverse: the eval tests
# see the eval module's private headers (src/eval).
target_include_directories(eval_tests PRIVATE ${PROJECT_SOURCE_DIR}/src/eval)
# The Box2D clock test sees the envs module's private header (src/envs/box2d_clock.hpp).
target_include_directories(envs_tests PRIVATE ${PROJECT_SOURCE_DIR}/src/envs)
# The toy environment test reads EnvSpecJson's JSON.
target_link_libraries(envs_tests PRIVATE nlohmann_json::nlohmann_json)
if(RKHS_BUILD_EXPERIMENTS)
  rkhs_add_module_tests(experiments)
  add_dependencies(experiments_tests rkhs)  # cli_test runs the program
  target_link_libraries(experiments_tests PRIVATE rkhs_fuzz_readers)  # fuzz_corpus_test
endif()

# The layering rule of src/modules.txt, checked on every include of include/ and src/.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME layering COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/layering_test.py
                               ${PROJECT_SOURCE_DIR})

# The sample-complexity slope fitter on synthetic data with a known slope (needs numpy: Debian's
# python3, as `rkhs plot` finds it).
if(RKHS_BUILD_EXPERIMENTS AND EXISTS /usr/bin/python3)
  add_test(NAME slope_fit COMMAND /usr/bin/python3
                                  ${CMAKE_CURRENT_SOURCE_DIR}/experiments/slope_fit_test.py
                                  ${PROJECT_SOURCE_DIR})
endif()

# rkhs plot on corrupt run folders: one line per broken file, broken runs excluded from n.
if(RKHS_BUILD_EXPERIMENTS)
  add_test(NAME plot_robustness COMMAND ${Python3_EXECUTABLE}
                                        ${CMAKE_CURRENT_SOURCE_DIR}/experiments/plot_test.py
                                        ${PROJECT_SOURCE_DIR})
endif()

# fit-q under mpirun (1, 2 and 3 ranks) against the single-process fit, and its errors (tests/mpi;
# skipped, with a message, where mpirun is not installed). One mpirun test at a time
# (RESOURCE_LOCK), beside the other tests: they mostly wait on mpirun's start and teardown (e.g.
# mpi_fit_q_errors: 9.3 s of wall time, 1.4 s of CPU), and alone at the end of the run (RUN_SERIAL,
# before) they left the cores idle for ~30 s.
if(RKHS_BUILD_EXPERIMENTS AND RKHS_WITH_MPI)
  foreach(case IN ITEMS equal config errors)
    add_test(NAME mpi_fit_q_${case}
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/mpi/mpi_fit_q_test.py
                     $<TARGET_FILE:rkhs> ${case})
    set_tests_properties(mpi_fit_q_${case} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 RESOURCE_LOCK mpirun LABELS mpi)
  endforeach()
  # `mpirun -np R rkhs run` of a landmark RKHS-PPO config against `rkhs run` (2 and 3 ranks).
  foreach(case IN ITEMS equal errors)
    add_test(NAME mpi_run_ppo_${case}
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/mpi/mpi_run_ppo_test.py
                     $<TARGET_FILE:rkhs> ${case})
    set_tests_properties(mpi_run_ppo_${case} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 RESOURCE_LOCK mpirun LABELS mpi)
  endforeach()
  # The errors cases: 4-5 failing runs under mpirun, 2-3 s each on the loaded 2-core machine
  # (8-12 s in all). Their TIMEOUT of 60 s is the check that a failure ends every rank promptly:
  # a rank left waiting in a collective hangs the test, and CTest fails it (killing mpirun and
  # its ranks) after 60 s instead of 900. No wall-clock figure is asserted. Sanitized builds
  # (scripts/run-sanitized-tests.sh, where ASan and UBSan slow every run) get 120 s.
  if(RKHS_SANITIZE)
    set(mpi_errors_timeout 120)
  else()
    set(mpi_errors_timeout 60)
  endif()
  set_tests_properties(mpi_fit_q_errors mpi_run_ppo_errors PROPERTIES TIMEOUT ${mpi_errors_timeout})
  # The build without MPI, checked from this one: configured into build/tests/configure_without_mpi
  # (7-40 s), no mpirun test registered, comm_serial.cpp (the only source it alone compiles)
  # compiled with its flags (tests/mpi/configure_without_mpi_test.py).
  add_test(NAME configure_without_mpi
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/mpi/configure_without_mpi_test.py
                   ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/configure_without_mpi
                   -G "${CMAKE_GENERATOR}" -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
                   -DCMAKE_BUILD_TYPE=${CMAKE_BUILD_TYPE} -DRKHS_BUILD_PYTHON=${RKHS_BUILD_PYTHON})
  set_tests_properties(configure_without_mpi PROPERTIES TIMEOUT 300 COST 10)
elseif(RKHS_BUILD_EXPERIMENTS)
  message(STATUS "RKHS_WITH_MPI is OFF: the mpirun tests (tests/mpi, ctest label mpi) are not "
                 "registered; rkhs runs on one process and refuses a launch on several ranks")
endif()

# scripts/slurm/sweep.sbatch as an array job on a single-node Slurm the test starts (munged,
# slurmctld, slurmd; about 25 s), against a local sweep (tests/slurm; skipped, with a message,
# where Slurm is not installed or the test is not root). Alone: ctest --test-dir build -L slurm
if(RKHS_BUILD_EXPERIMENTS)
  add_test(NAME slurm_sweep
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_sweep_test.py
                   $<TARGET_FILE:rkhs> ${PROJECT_SOURCE_DIR})
  set_tests_properties(slurm_sweep PROPERTIES LABELS slurm SKIP_RETURN_CODE 77 TIMEOUT 300 COST 25)
endif()

# The Python bindings: pytest on build/python, one CTest per test file (so -j runs
# them side by side). Needs Debian's python3-pytest and python3-numpy.
if(RKHS_BUILD_PYTHON)
  set(files test_kernels_eval test_envs test_ppo test_irl test_experiments test_policy_files
            test_python_env test_gym_api test_gym_registration test_env_checker)
  if(RKHS_PYTHON_STUBS)
    list(APPEND files test_stubs)   # the stub the build writes (python/gen_stubs.py)
  endif()
  foreach(file IN LISTS files)
    add_test(NAME python_${file}
             COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/python/${file}.py)
    set_tests_properties(python_${file} PROPERTIES
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;RKHS_BIN=$<TARGET_FILE:rkhs>;RKHS_SOURCE_DIR=${PROJECT_SOURCE_DIR};OMP_WAIT_POLICY=passive"
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  endforeach()
endif()

# Installing the Python module as a user does (tests/packaging, label packaging; docs/python.md,
# "Installing"): packaging_pip copies the source tree, makes a venv and runs
# `pip install --no-build-isolation` in it, which compiles the module and the libraries it links
# (setup.py -> CMake; ccache when CMAKE_CXX_COMPILER_LAUNCHER says so); packaging_install runs
# `cmake --install` into a temporary prefix and the program and the module from there. Skipped
# (77), with a message, where python3-venv or python3-wheel is missing. Not in sanitized builds.
if(RKHS_BUILD_PYTHON AND RKHS_PYTHON_STUBS)
  set(packaging_test ${CMAKE_CURRENT_SOURCE_DIR}/packaging/packaging_test.py)
  add_test(NAME packaging_pip
           COMMAND ${Python_EXECUTABLE} ${packaging_test} pip ${PROJECT_SOURCE_DIR}
                   ${CMAKE_CURRENT_BINARY_DIR}/packaging_pip ${PROJECT_VERSION})
  add_test(NAME packaging_install
           COMMAND ${Python_EXECUTABLE} ${packaging_test} install ${PROJECT_BINARY_DIR}
                   ${CMAKE_CURRENT_BINARY_DIR}/packaging_install ${PROJECT_VERSION}
                   ${RKHS_PYTHON_INSTALL_DIR})
  set_tests_properties(packaging_pip packaging_install PROPERTIES LABELS packaging
                       SKIP_RETURN_CODE 77)
  set_tests_properties(packaging_pip PROPERTIES TIMEOUT 2400 COST 30)
endif()
