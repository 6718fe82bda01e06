#include "testing/synthetic_data.hpp"

#include <cmath>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::testing {
namespace {

// CartPole-v1 constants (envs-spec.md).
constexpr double kGravity = 9.8;
constexpr double kMassPole = 0.1;
constexpr double kTotalMass = 1.1;
constexpr double kHalfLength = 0.5;
constexpr double kPoleMassLength = 0.05;
constexpr double kForce = 10.0;
constexpr double kTau = 0.02;
constexpr double kXThreshold = 2.4;
constexpr double kThetaThreshold = 0.20943951023931953;

// One explicit-Euler step of Gymnasium's CartPole equations; positions use the old velocities.
Eigen::Vector4d CartPoleEulerStep(const Eigen::Vector4d& s, int action) {
  const double force = action == 1 ? kForce : -kForce;
  const double theta = s[2], theta_dot = s[3];
  const double c = std::cos(theta), sn = std::sin(theta);
  const double q = (force + kPoleMassLength * theta_dot * theta_dot * sn) / kTotalMass;
  const double theta_acc =
      (kGravity * sn - c * q) / (kHalfLength * (4.0 / 3.0 - kMassPole * c * c / kTotalMass));
  const double x_acc = q - kPoleMassLength * theta_acc * c / kTotalMass;
  return {s[0] + kTau * s[1], s[1] + kTau * x_acc, s[2] + kTau * s[3], s[3] + kTau * theta_acc};
}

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
  data.num_actions = 2;
  data.states.resize(n, 4);
  data.actions.resize(n);
  data.rewards = Eigen::VectorXd::Ones(n);
  data.next_states.resize(n, 4);
  data.done.resize(n);
  data.next_actions.resize(n);
  data.next_action_probs.resize(n, 2);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector4d s;
    for (int k = 0; k < 4; ++k) s[k] = ranges[k] * (2.0 * unit(rng) - 1.0);
    data.states.row(i) = s.transpose();
    // Behaviour: uniform with probability epsilon, otherwise the target policy.
    const bool explore = unit(rng) < options.behaviour_epsilon;
    const double p_push = ProbabilityOfPush(s.transpose(), options);
    const double u = unit(rng);
    data.actions[i] = explore ? (u < 0.5 ? 0 : 1) : (u < p_push ? 1 : 0);

    const Eigen::Vector4d next = CartPoleEulerStep(s, data.actions[i]);
    data.next_states.row(i) = next.transpose();
    const bool out = next[0] < -kXThreshold || next[0] > kXThreshold ||
                     next[2] < -kThetaThreshold || next[2] > kThetaThreshold;
    data.done[i] = out ? 1.0 : 0.0;
    const double p_next = ProbabilityOfPush(next.transpose(), options);
    data.next_action_probs(i, 0) = 1.0 - p_next;
    data.next_action_probs(i, 1) = p_next;
    data.next_actions[i] = unit(rng) < p_next ? 1 : 0;
  }
  return data;
}

}  // namespace rkhs::testing
