find_package(GTest REQUIRED)
include(GoogleTest)
# Tests by module: tests/<m>/<file>_test.cpp becomes the executable <m>_<file>_test, linked to
# its module rkhs_<m> and the shared fixtures (tests/testing) only. CTest names carry the
# executable as prefix. Files named *_slow_test.cpp get the CTest label "slow" (statistical
# learning tests), excluded from the default run with `ctest -LE slow`.
function(rkhs_add_test module file)
  get_filename_component(stem ${file} NAME_WE)
  set(name ${module}_${stem})
  add_executable(${name} ${module}/${file})
  target_link_libraries(${name} PRIVATE rkhs_${module} rkhs_testing rkhs_private_options
                                        GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE RKHS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             RKHS_BINARY_DIR="${PROJECT_BINARY_DIR}")
  if(stem MATCHES "_slow_test$")
    gtest_discover_tests(${name} TEST_PREFIX "${name}." PROPERTIES LABELS slow DISCOVERY_TIMEOUT 60)
  else()
    gtest_discover_tests(${name} TEST_PREFIX "${name}." DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

rkhs_add_test(base transitions_test.cpp)
rkhs_add_test(base options_test.cpp)
rkhs_add_test(base atomic_file_test.cpp)
rkhs_add_test(base memory_test.cpp)
rkhs_add_test(kernels kernels_test.cpp)
rkhs_add_test(eval fixed_point_krr_test.cpp)
# The Nystrom preconditioner's Woodbury apply is checked against a dense inverse: the test sees
# the eval module's private headers (src/eval).
rkhs_add_test(eval nystrom_preconditioner_test.cpp)
target_include_directories(eval_nystrom_preconditioner_test PRIVATE ${PROJECT_SOURCE_DIR}/src/eval)
rkhs_add_test(rl rollout_test.cpp)
rkhs_add_test(envs cartpole_test.cpp)
rkhs_add_test(envs acrobot_test.cpp)
rkhs_add_test(envs conformance_test.cpp)
rkhs_add_test(envs options_test.cpp)
rkhs_add_test(tabular mdp_test.cpp)
rkhs_add_test(tabular soft_values_test.cpp)
rkhs_add_test(reference chain_test.cpp)
rkhs_add_test(irl dual_test.cpp)
rkhs_add_test(irl geometry_test.cpp)
rkhs_add_test(irl reward_update_test.cpp)
rkhs_add_test(irl discriminator_test.cpp)
rkhs_add_test(irl continuous_irl_test.cpp)
rkhs_add_test(irl continuous_irl_slow_test.cpp)
rkhs_add_test(policy softmax_policy_test.cpp)
rkhs_add_test(policy rkhs_ppo_test.cpp)
rkhs_add_test(policy q_baseline_test.cpp)
rkhs_add_test(policy rkhs_ppo_slow_test.cpp)
rkhs_add_test(search ppo_clip_test.cpp)
rkhs_add_test(search ppo_clip_slow_test.cpp)
rkhs_add_test(search gaussian_search_test.cpp)
rkhs_add_test(search improvement_bounds_test.cpp)
rkhs_add_test(search implicit_trust_vi_test.cpp)
if(RKHS_BUILD_EXPERIMENTS)
  rkhs_add_test(experiments runner_test.cpp)
  rkhs_add_test(experiments experiment_kind_test.cpp)
  rkhs_add_test(experiments reps_cartpole_slow_test.cpp)
  rkhs_add_test(experiments search_experiment_test.cpp)
  rkhs_add_test(experiments cli_test.cpp)
  add_dependencies(experiments_cli_test rkhs)  # it runs the program
  rkhs_add_test(experiments ppo_experiment_test.cpp)
  rkhs_add_test(experiments sample_complexity_slow_test.cpp)
  rkhs_add_test(experiments option_bounds_test.cpp)
  rkhs_add_test(experiments chain_mirror_descent_test.cpp)
  rkhs_add_test(experiments fuzz_corpus_test.cpp)
  target_link_libraries(experiments_fuzz_corpus_test PRIVATE rkhs_fuzz_readers)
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

# The Python bindings (issue 17): pytest on build/python, one CTest per test file (so -j runs
# them side by side). Needs Debian's python3-pytest and python3-numpy.
if(RKHS_BUILD_PYTHON)
  foreach(file IN ITEMS test_kernels_eval test_envs test_ppo test_irl test_experiments)
    add_test(NAME python_${file}
             COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/python/${file}.py)
    set_tests_properties(python_${file} PROPERTIES
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;RKHS_BIN=$<TARGET_FILE:rkhs>;RKHS_SOURCE_DIR=${PROJECT_SOURCE_DIR};OMP_WAIT_POLICY=passive"
      WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  endforeach()
endif()
