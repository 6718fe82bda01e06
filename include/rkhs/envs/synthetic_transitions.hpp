// rkhs/envs/synthetic_transitions.hpp — generated CartPole-v1 data sets, defined once and shared
// by the program's `rkhs demo-eval`, the tests and the benchmarks (in the library, so that the
// shipped program links no test code).
//
// MakeCartPoleLikeTransitions draws n independent CartPole-v1 transitions: a state near upright,
// an action of a random-ish behaviour policy, one step of the real environment from that state
// (rkhs::envs "cartpole", analytic backend = Gymnasium's explicit Euler, unrounded observations;
// reward 1, done when the new state is out of bounds: |x| > 2.4 or |theta| > 12 degrees), and the
// next-action fields of a fixed softmax target policy pi: pi(.|s') and a sampled a' ~ pi(.|s'). The
// transitions are i.i.d. draws, not trajectories, so the data set is off-policy whenever
// behaviour_epsilon > 0.
#pragma once

#include <Eigen/Dense>
#include <cstdint>

#include "rkhs/base/transitions.hpp"

namespace rkhs::envs {

/// Knobs of the generated CartPole-like data set. Defaults give about 2-3% terminal transitions.
struct CartPoleLikeOptions {
  /// Probability that the behaviour action is uniform over {0, 1} instead of drawn from pi.
  /// Default 0.5: half on-policy, half exploratory.
  double behaviour_epsilon = 0.5;
  /// Target softmax policy: pi(1|s) = sigmoid(policy_weights . s / temperature), pi(0|s) =
  /// 1 - pi(1|s). The default weights (x, x_dot, theta, theta_dot) = (0.5, 1, 20, 3) push the cart
  /// towards the side the pole leans to: a balancing heuristic, not an optimal policy.
  Eigen::Vector4d policy_weights{0.5, 1.0, 20.0, 3.0};
  /// Softmax temperature > 0. Default 1.
  double temperature = 1.0;
  /// States are drawn uniformly from [-range, range] per component (x in m, x_dot in m/s, theta
  /// in rad, theta_dot in rad/s). theta_range 0.2 rad is just inside the 0.2094 rad termination
  /// angle, so some steps terminate.
  double x_range = 2.0;
  double x_dot_range = 1.0;
  double theta_range = 0.2;
  double theta_dot_range = 1.0;
};

/// n >= 1 transitions (d = 4, num_actions = 2) with both next_actions and next_action_probs,
/// deterministic for a seed (std::mt19937_64). Throws rkhs::Error if n < 1 or an option is out of
/// range.
base::Transitions MakeCartPoleLikeTransitions(int n, std::uint64_t seed,
                                              const CartPoleLikeOptions& options = {});

/// The target policy of CartPoleLikeOptions at the rows of `states` (n x 4): n x 2 probabilities.
Eigen::MatrixXd CartPoleLikeTargetPolicy(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                         const CartPoleLikeOptions& options = {});

}  // namespace rkhs::envs
