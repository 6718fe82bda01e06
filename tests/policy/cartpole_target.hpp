// policy/cartpole_target.hpp — the RKHS-PPO settings of experiments/configs/targets/
// cartpole_box2d.toml (the landmark span on raw CartPole states) as options, written once for
// the tests that train with them; tests/experiments/experiment_kind_test.cpp checks that they
// are the committed config's, key by key. Header-only, beside the policy tests (its users link
// rkhs_policy).
#pragma once

#include <Eigen/Dense>

#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"

namespace rkhs::testing {

/// targets/cartpole_box2d.toml's options (seed 0, 300 iterations); callers cut what they must.
inline policy::RkhsPpo::Options CartPoleTargetOptions() {
  policy::RkhsPpo::Options o;
  o.max_iterations = 300;
  o.step.rule = policy::StepRule::kKlTarget;
  o.step.kl_target = 0.05;
  o.step.kl_power = 1.0;
  o.samples.initial = 1000;
  o.replay_batches = 0;
  o.replay_max_transitions = 10000;
  o.kernel.type = kernels::KernelType::kGaussian;
  o.kernel.bandwidths = Eigen::Vector4d(0.5, 0.5, 0.05, 0.5);
  o.standardize = policy::Standardization::kNone;
  o.behavior_epsilon = 0.1;
  o.policy.representation = policy::Representation::kLandmark;
  o.landmarks.ald_threshold = 0.05;
  o.landmarks.max_size = 1000;
  o.eval_every = 1;
  o.eval_episodes = 100;
  return o;
}

}  // namespace rkhs::testing
