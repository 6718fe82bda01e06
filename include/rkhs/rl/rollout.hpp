// rkhs/rl/rollout.hpp — the one rollout loop: an environment and a stochastic policy in,
// rkhs::base::Transitions out (docs/design.md §3-4). Every trainer collects its data here,
// so that episodes are seeded, actions drawn and transitions recorded the same way everywhere.
//
// Seeding rule (owned by the collector): with Options::seed = s, training episode j (j = 0, 1,
// ... over the collector's lifetime) starts with env.Reset(StreamSeed(s, Stream::kEpisodes, j)),
// and every action is drawn from one generator seeded with StreamSeed(s, kPolicySampling, 0),
// by inversion of one uniform (base::SampleIndex) on pi(. | obs).
//
// Each action is sampled once: the draw a'_i ~ pi(. | s'_i) recorded as next action is the
// action executed at step i + 1 when the episode goes on within the call. The first action of
// each Collect call is drawn from the policy given to that call (a changed policy takes effect
// immediately).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/state_archive.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::rl {

/// What one RolloutCollector::Collect call returns.
struct Rollout {
  /// The n transitions, docs/interfaces.md's fields: states are observations, `done` is 1 only for
  /// a terminal next state (truncation is 0). next_actions (when recorded) is the action the
  /// policy draws at s'_i: for a transition that does not end its episode it is exactly
  /// a_{i+1}; at an episode end it is drawn but never executed. next_action_probs (when
  /// recorded) is pi(. | s'_i).
  base::Transitions data;
  /// n flags, 1 where the episode was cut by the time limit at transition i and s'_i is not
  /// terminal (s'_i is then the last observation of that episode, not a reset state; it still
  /// bootstraps, done = 0).
  Eigen::VectorXi truncated;
  /// n x A: the policy's logits f(s_i, .) at every recorded state (when record_logits).
  Eigen::MatrixXd logits;
  /// A: how often each action was taken in this call.
  std::vector<std::int64_t> action_counts;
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
    /// The one seed of the episode and action streams (see the header comment).
    std::uint64_t seed = 0;
    /// Keep the episode in progress across Collect calls (true, the PPO setting) or start
    /// every call with a fresh episode (false; the unfinished episode is dropped, uncounted).
    bool continue_episodes = true;
    /// Record next_actions (a'_i ~ pi(. | s'_i)). Default true: the sampled form needs it, and
    /// the draw is the next step's action anyway.
    bool record_next_actions = true;
    /// Record next_action_probs (pi(. | s'_i), the expected form). Default true: it comes from
    /// the same policy evaluation as the draw.
    bool record_next_action_probs = true;
    /// Record the logits f(s_i, .) in Rollout::logits. Default false.
    bool record_logits = false;

    /// Every combination of the fields above is valid; kept for the Options idiom.
    bool IsValid(std::string* why) const;
  };

  /// Takes ownership of env. Throws rkhs::Error if env is null.
  RolloutCollector(std::unique_ptr<Environment> env, Options options);
  explicit RolloutCollector(std::unique_ptr<Environment> env)
      : RolloutCollector(std::move(env), Options{}) {}

  /// Collects num_steps >= 1 transitions with `policy`. Throws rkhs::Error if num_steps < 1 or
  /// the policy's action count differs from the environment's (or its probabilities are
  /// malformed, for a ProbabilityPolicy).
  Rollout Collect(int num_steps, const StochasticPolicy& policy);

  Environment& env() { return *env_; }
  const Environment& env() const { return *env_; }
  const Options& options() const { return options_; }
  /// Transitions collected over all calls.
  std::int64_t total_steps() const { return total_steps_; }
  /// Episodes started (reset) and ended over all calls.
  std::int64_t episodes_started() const { return episodes_started_; }
  std::int64_t episodes_finished() const { return episodes_finished_; }
  /// Return and length so far of the episode in progress (0 if none).
  double current_episode_return() const { return episode_return_; }
  int current_episode_length() const { return episode_length_; }

  /// The collector's state (a checkpoint's): counters, the action generator, the episode in
  /// progress. The environment is not serialized: loading resets it with the episode's seed and
  /// replays the episode's actions (environments are deterministic given the seed and the
  /// actions), then checks that the observation reached is the saved one bit for bit (rkhs::Error
  /// otherwise). Load into a collector built with the same environment and options.
  void Transfer(base::StateArchive& ar);

 private:
  std::unique_ptr<Environment> env_;
  Options options_;
  std::mt19937_64 policy_rng_;
  Eigen::VectorXd obs_;
  bool in_episode_ = false;
  double episode_return_ = 0.0;
  int episode_length_ = 0;
  std::vector<int> episode_actions_;  ///< the actions of the episode in progress (Transfer)
  std::int64_t total_steps_ = 0;
  std::int64_t episodes_started_ = 0;
  std::int64_t episodes_finished_ = 0;
};

}  // namespace rkhs::rl
