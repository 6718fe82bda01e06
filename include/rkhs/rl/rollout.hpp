// rkhs/rl/rollout.hpp — policies as callables and the rollout collector that turns an environment
// and a policy into rkhs::base::Transitions.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <vector>

#include "rkhs/base/transitions.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::rl {


/// Samples an action for an observation, using the rollout's policy generator.
using Policy = std::function<int(const Eigen::VectorXd& obs, std::mt19937_64& rng)>;
/// pi(. | obs): num_actions non-negative probabilities summing to 1 (within 1e-9).
using ActionProbabilities = std::function<Eigen::VectorXd(const Eigen::VectorXd& obs)>;

/// A policy that samples from `probs` (one uniform draw per action, by inversion).
Policy SamplingPolicy(ActionProbabilities probs);
/// The uniformly random policy over num_actions actions.
Policy UniformRandomPolicy(int num_actions);

/// What one RolloutCollector::Collect call returns.
struct Rollout {
  /// The n transitions, INTERFACES.md's fields: states are observations, `done` is 1 only for
  /// a terminal next state (truncation is 0). next_actions (when recorded) is the action the
  /// policy draws at s'_i: for a transition that does not end its episode it is exactly
  /// a_{i+1}; at an episode end it is drawn but never executed. next_action_probs (when a
  /// probabilities callable is given) is pi(. | s'_i).
  base::Transitions data;
  /// n flags, 1 where the episode was cut by the time limit at transition i and s'_i is not
  /// terminal (s'_i is then the last observation of that episode, not a reset state; it still
  /// bootstraps, done = 0).
  Eigen::VectorXi truncated;
  /// Undiscounted returns and lengths of the episodes that ended (terminated or truncated)
  /// during this call, in order. An episode that started in an earlier call is counted whole.
  std::vector<double> episode_returns;
  std::vector<int> episode_lengths;
  /// Mean of episode_returns, or NaN when no episode ended in this call.
  double MeanEpisodeReturn() const;
};

/// Steps an environment with a policy and collects transitions; with continue_episodes the
/// episode in progress carries over from one Collect call to the next (the PPO loop calls
/// Collect(n_k) once per iteration with the current policy).
class RolloutCollector {
 public:
  struct Options {
    /// Seed of the first env.Reset(seed) and of the policy generator (an independent stream
    /// of the same seed). Later episodes use env.Reset() (the environment's own stream).
    std::uint64_t seed = 0;
    /// Keep the episode in progress across Collect calls (true, the PPO setting) or start
    /// every call with a fresh episode (false; the unfinished episode is dropped, uncounted).
    bool continue_episodes = true;
    /// Record next_actions (a'_i ~ pi(. | s'_i)). Default true: the sampled form needs it and
    /// it costs one policy call per step that is reused as the next step's action.
    bool record_next_actions = true;

    /// Every combination of the fields above is valid; kept for the Options idiom.
    bool IsValid(std::string* why) const;
  };

  /// Takes ownership of env. Throws rkhs::Error if env is null or options are invalid.
  RolloutCollector(std::unique_ptr<Environment> env, Options options);
  explicit RolloutCollector(std::unique_ptr<Environment> env)
      : RolloutCollector(std::move(env), Options{}) {}

  /// Collects num_steps >= 1 transitions with `policy`. If `probs` is given, also records
  /// pi(. | s'_i) for every transition (throws rkhs::Error if it returns a wrong-sized or
  /// non-normalised vector). The first action of each call is drawn from the policy given to
  /// that call, so a changed policy takes effect immediately.
  Rollout Collect(int num_steps, const Policy& policy, const ActionProbabilities& probs = {});

  Environment& env() { return *env_; }
  const Environment& env() const { return *env_; }
  /// base::Transitions collected over all calls.
  std::int64_t total_steps() const { return total_steps_; }
  /// Episodes that ended over all calls.
  std::int64_t episodes_finished() const { return episodes_finished_; }
  /// Return and length so far of the episode in progress (0 if none).
  double current_episode_return() const { return episode_return_; }
  int current_episode_length() const { return episode_length_; }

 private:
  std::unique_ptr<Environment> env_;
  Options options_;
  std::mt19937_64 policy_rng_;
  Eigen::VectorXd obs_;
  bool in_episode_ = false;
  bool seeded_ = false;
  double episode_return_ = 0.0;
  int episode_length_ = 0;
  std::int64_t total_steps_ = 0;
  std::int64_t episodes_finished_ = 0;
};

}  // namespace rkhs::rl
