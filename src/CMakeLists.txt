# The library modules (docs/design.md §1). The graph of what links what is src/modules.txt;
# the source lists are explicit (no globs): a new file is added here, next to its module.
rkhs_read_module_graph(${CMAKE_CURRENT_SOURCE_DIR}/modules.txt)

rkhs_add_module(base
  SOURCES base/atomic_file.cpp base/comm.cpp base/input_file.cpp base/memory.cpp base/process.cpp
          base/image.cpp base/random.cpp base/state_archive.cpp base/threads.cpp base/transitions.cpp
  PUBLIC_LIBS Eigen3::Eigen)
# The world communicator (rkhs/base/comm.hpp): MPI's with RKHS_WITH_MPI, else one rank. Only
# comm_mpi.cpp sees <mpi.h>: MPI's include directories and flags are set on that file alone (the
# module's precompiled header stays valid for the others), its libraries linked to the module.
if(RKHS_WITH_MPI)
  target_sources(rkhs_base PRIVATE base/comm_mpi.cpp)
  set_source_files_properties(base/comm_mpi.cpp PROPERTIES
    SKIP_PRECOMPILE_HEADERS ON
    INCLUDE_DIRECTORIES "${MPI_CXX_INCLUDE_DIRS}"
    COMPILE_OPTIONS "${MPI_CXX_COMPILE_OPTIONS}"
    COMPILE_DEFINITIONS "${MPI_CXX_COMPILE_DEFINITIONS}")
  target_link_libraries(rkhs_base PRIVATE ${MPI_CXX_LIBRARIES})
  if(MPI_CXX_LINK_FLAGS)
    target_link_options(rkhs_base INTERFACE ${MPI_CXX_LINK_FLAGS})
  endif()
else()
  target_sources(rkhs_base PRIVATE base/comm_serial.cpp)
endif()

rkhs_add_module(kernels
  SOURCES kernels/kernels.cpp kernels/kernel_expansion.cpp kernels/standardizer.cpp
          kernels/state_action_kernel.cpp
  PUBLIC_LIBS OpenMP::OpenMP_CXX)

rkhs_add_module(eval
  SOURCES eval/fixed_point_krr.cpp eval/solve_report.cpp eval/problem.cpp eval/operator.cpp
          eval/solvers/solver_common.cpp eval/solvers/dense_lu.cpp eval/solvers/kgd.cpp
          eval/solvers/krylov.cpp eval/solvers/nystrom.cpp eval/solvers/nystrom_preconditioner.cpp
          eval/solvers/sparse_lu.cpp eval/solvers/solver_table.cpp eval/dense_system.cpp
          eval/distributed_fit.cpp
  PRIVATE_LIBS UMFPACK::UMFPACK)

rkhs_add_module(rl
  SOURCES rl/environment.cpp rl/continuous_environment.cpp rl/time_limit.cpp rl/stochastic_policy.cpp rl/rollout.cpp
          rl/evaluation.cpp rl/training_record.cpp rl/callbacks.cpp rl/policy_file.cpp
  PRIVATE_LIBS nlohmann_json::nlohmann_json)

rkhs_add_module(envs
  SOURCES envs/registry.cpp envs/spec_json.cpp envs/cartpole.cpp envs/cartpole_box2d.cpp
          envs/acrobot.cpp envs/acrobot_box2d.cpp envs/bandit.cpp envs/render.cpp envs/synthetic_transitions.cpp
          envs/pendulum.cpp envs/continuous_registry.cpp envs/box2d_clock.cpp
  PRIVATE_LIBS box2d::box2d nlohmann_json::nlohmann_json ${CMAKE_DL_LIBS})

rkhs_add_module(tabular
  SOURCES tabular/mdp.cpp tabular/occupancy_solver.cpp tabular/soft_values.cpp
  PUBLIC_LIBS OpenMP::OpenMP_CXX
  PRIVATE_LIBS nlohmann_json::nlohmann_json UMFPACK::UMFPACK)

rkhs_add_module(irl
  SOURCES irl/features.cpp irl/dual.cpp irl/geometry.cpp irl/dual_newton.cpp
          irl/reward_update.cpp irl/expert.cpp irl/discriminator.cpp irl/continuous_irl.cpp
          irl/demonstrations.cpp irl/lanczos.cpp)

rkhs_add_module(policy
  SOURCES policy/softmax_policy.cpp policy/step_schedule.cpp policy/rkhs_ppo.cpp
          policy/landmark_span.cpp
          policy/training_callbacks.cpp
  PRIVATE_LIBS nlohmann_json::nlohmann_json)

rkhs_add_module(search
  SOURCES search/mlp.cpp search/adam.cpp search/gae.cpp search/on_policy.cpp search/ppo_clip.cpp search/trpo.cpp search/itrpo.cpp
          search/gaussian_search.cpp search/episodic_search.cpp search/improvement_bounds.cpp
          search/implicit_trust_vi.cpp search/moto.cpp
  PUBLIC_LIBS OpenMP::OpenMP_CXX
  PRIVATE_LIBS NLopt::nlopt nlohmann_json::nlohmann_json)

rkhs_add_module(reference
  SOURCES reference/chain.cpp reference/garnet_reference.cpp reference/kinked_chain.cpp
          reference/tabular_reference.cpp)

if(RKHS_BUILD_EXPERIMENTS)
  rkhs_add_module(experiments
    SOURCES experiments/runner.cpp experiments/experiment_kind.cpp experiments/ppo_experiment.cpp experiments/ppo_clip_experiment.cpp experiments/trpo_experiment.cpp experiments/itrpo_experiment.cpp experiments/env_config.cpp
            experiments/policy_files.cpp
            experiments/config_fields.cpp experiments/irl_experiment.cpp experiments/irl_continuous_experiment.cpp
            experiments/search_experiment.cpp
            experiments/sample_complexity_experiment.cpp experiments/fit_q_experiment.cpp
            experiments/chain_mirror_descent_experiment.cpp experiments/moto_experiment.cpp
            experiments/source_dir.cpp
    PUBLIC_LIBS CLI11::CLI11 tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json)
  target_compile_definitions(rkhs_experiments PUBLIC RKHS_VERSION="${PROJECT_VERSION}")
  # The source folder (git's commit in summary.json, the plotting scripts) only where it is read:
  # an absolute path in every compilation's flags would make another copy of the tree (the
  # packaging test's pip build) miss the compiler cache on all of them (scripts/build-env.sh).
  set_source_files_properties(experiments/source_dir.cpp PROPERTIES
    COMPILE_DEFINITIONS RKHS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# Unity batches for every module (cmake/RkhsUnity.cmake), after the per-source settings above.
foreach(m IN ITEMS base kernels eval rl envs tabular irl policy search reference)
  rkhs_unity_build(rkhs_${m})
endforeach()
if(RKHS_BUILD_EXPERIMENTS)
  rkhs_unity_build(rkhs_experiments)
endif()

# Precompiled headers for every module (cmake/RkhsModules.cmake).
rkhs_use_module_pch(base kernels eval rl envs tabular irl policy search reference)
if(RKHS_BUILD_EXPERIMENTS)
  rkhs_use_module_pch(experiments)
endif()
