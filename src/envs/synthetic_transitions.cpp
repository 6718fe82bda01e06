// CartPole-like transitions from one step of the analytic cartpole environment.
#include "rkhs/envs/synthetic_transitions.hpp"

#include <cmath>
#include <memory>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs {
namespace {

double ProbabilityOfPush(const Eigen::Ref<const Eigen::RowVectorXd>& s,
                         const CartPoleLikeOptions& o) {
  const double u = s.dot(o.policy_weights.transpose()) / o.temperature;
  return 1.0 / (1.0 + std::exp(-u));
}

void CheckOptions(const CartPoleLikeOptions& o) {
  if (!(o.behaviour_epsilon >= 0.0 && o.behaviour_epsilon <= 1.0))
    throw Error(FieldValue("behaviour_epsilon", o.behaviour_epsilon) + ": must be in [0, 1]");
  if (!(o.temperature > 0.0) || !std::isfinite(o.temperature))
    throw Error(FieldValue("temperature", o.temperature) + ": must be a finite number > 0");
  if (!o.policy_weights.allFinite()) throw Error("policy_weights: must be finite");
  const double ranges[] = {o.x_range, o.x_dot_range, o.theta_range, o.theta_dot_range};
  const char* names[] = {"x_range", "x_dot_range", "theta_range", "theta_dot_range"};
  for (int k = 0; k < 4; ++k)
    if (!(ranges[k] >= 0.0) || !std::isfinite(ranges[k]))
      throw Error(FieldValue(names[k], ranges[k]) + ": must be a finite number >= 0");
}

}  // namespace

Eigen::MatrixXd CartPoleLikeTargetPolicy(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                         const CartPoleLikeOptions& options) {
  CheckOptions(options);
  if (states.cols() != 4)
    throw Error(FieldValue("states.cols()", states.cols()) + ": CartPole states have 4 components");
  Eigen::MatrixXd pi(states.rows(), 2);
  for (Eigen::Index i = 0; i < states.rows(); ++i) {
    const double p1 = ProbabilityOfPush(states.row(i), options);
    pi(i, 0) = 1.0 - p1;
    pi(i, 1) = p1;
  }
  return pi;
}

base::Transitions MakeCartPoleLikeTransitions(int n, std::uint64_t seed,
                                              const CartPoleLikeOptions& options) {
  if (n < 1) throw Error(FieldValue("n", n) + ": must be >= 1");
  CheckOptions(options);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const double ranges[] = {options.x_range, options.x_dot_range, options.theta_range,
                           options.theta_dot_range};

  base::Transitions data;
  data.Resize(n, 4, 2);
  data.next_actions.resize(n);
  data.next_action_probs.resize(n, 2);
  EnvOptions env_options;
  env_options.max_episode_steps = 0;
  env_options.Set("float32_observations", false);
  const std::unique_ptr<rl::Environment> env = MakeEnvironment("cartpole", env_options);
  Eigen::VectorXd next(4);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector4d s;
    for (int k = 0; k < 4; ++k) s[k] = ranges[k] * (2.0 * unit(rng) - 1.0);
    data.states.row(i) = s.transpose();
    // Behaviour: uniform with probability epsilon, otherwise the target policy.
    const bool explore = unit(rng) < options.behaviour_epsilon;
    const double p_push = ProbabilityOfPush(s.transpose(), options);
    const double u = unit(rng);
    data.actions[i] = explore ? (u < 0.5 ? 0 : 1) : (u < p_push ? 1 : 0);

    // One step of the real environment from s: CartPole-v1's analytic backend (Gymnasium's
    // explicit Euler), unrounded observations, no time limit.
    env->SetState(s);
    const rl::StepOutcome step = env->StepInto(data.actions[i], next);
    data.next_states.row(i) = next.transpose();
    data.rewards[i] = step.reward;
    data.done[i] = step.terminated ? 1.0 : 0.0;
    const double p_next = ProbabilityOfPush(next.transpose(), options);
    data.next_action_probs(i, 0) = 1.0 - p_next;
    data.next_action_probs(i, 1) = p_next;
    data.next_actions[i] = unit(rng) < p_next ? 1 : 0;
  }
  return data;
}

}  // namespace rkhs::envs
