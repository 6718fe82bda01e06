// policy/cartpole_target.hpp — the RKHS-PPO settings of experiments/configs/targets/
// cartpole_box2d.toml (the landmark span on raw CartPole states) as options, written once for
// the tests that train with them; tests/experiments/experiment_kind_test.cpp checks that they
// are the committed config's, key by key. Also the short landmark run the distributed and
// warm-start tests build on. Header-only, beside the policy tests (its users link rkhs_policy).
#pragma once

#include <Eigen/Dense>
#include <cstdint>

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

/// A short landmark run on CartPole: `iterations` iterations of `initial` transitions, seed
/// `seed`, Gaussian kernel of length scale 1 on first-batch standardized states (so the
/// standardizer is not the identity), ALD threshold 0.05 and at most `max_size` atoms, no
/// replay, the state-value baseline, exploring collection (epsilon 0.1), no evaluations.
inline policy::RkhsPpo::Options SmallLandmarkCartPoleOptions(int seed, int iterations,
                                                             int initial, int max_size) {
  policy::RkhsPpo::Options o;
  o.seed = static_cast<std::uint64_t>(seed);
  o.max_iterations = iterations;
  o.samples.initial = initial;
  o.kernel.type = kernels::KernelType::kGaussian;
  o.kernel.bandwidth = 1.0;
  o.standardize = policy::Standardization::kFirstBatch;
  o.policy.representation = policy::Representation::kLandmark;
  o.landmarks.ald_threshold = 0.05;
  o.landmarks.max_size = max_size;
  o.replay_batches = 0;
  o.q_baseline = policy::QBaseline::kStateValue;
  o.behavior_epsilon = 0.1;
  o.eval_every = 0;
  return o;
}

}  // namespace rkhs::testing
