// rkhs/rl/evaluation.hpp — Monte-Carlo evaluation of a policy: the mean undiscounted return over
// separately seeded episodes. The one evaluation that RKHS-PPO, REPS, MORE and PPO-clip report,
// so that their eval_return columns are comparable.
//
// Episode j (j = 0 .. episodes-1) runs on a fresh clone of the environment reset with
// StreamSeed(seed, Stream::kEvalEpisodes, j); its actions are drawn (by inversion, one uniform
// each) from a generator seeded with StreamSeed(seed, Stream::kEvalPolicy, j), or are greedy.
// The same seed gives the same episodes for every policy (common random numbers: evaluations
// of successive policies are comparable).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::rl {

struct EvaluationOptions {
  /// Episodes (>= 1). Default 5.
  int episodes = 5;
  /// The index of the first episode: episodes first_episode .. first_episode + episodes - 1 are
  /// run (each seeded by its index, so a range of them is the same episodes whoever runs it:
  /// a distributed evaluation splits the indices over its ranks). Default 0.
  int first_episode = 0;
  /// Seed of the episode and action streams. Default 0.
  std::uint64_t seed = 0;
  /// Act greedily (argmax of the logits, lowest index on ties) instead of sampling.
  bool greedy = false;
  /// Episodes are cut after this many steps when the environment has no time limit of its own
  /// (spec().max_episode_steps == 0). Default 100000.
  int max_episode_steps = 100000;

  /// False, naming the field, for episodes < 1 or max_episode_steps < 1.
  bool IsValid(std::string* why) const;
};

struct EvaluationResult {
  double mean_return = 0.0;     ///< mean of returns
  std::vector<double> returns;  ///< undiscounted return of each episode
  std::vector<int> lengths;     ///< steps of each episode
};

/// Runs options.episodes episodes of `policy` on clones of `environment` (the environment
/// itself is not stepped). Throws rkhs::Error for invalid options or a policy whose action
/// count differs from the environment's.
EvaluationResult MonteCarloEvaluate(const StochasticPolicy& policy, const Environment& environment,
                                    const EvaluationOptions& options);

/// Monte-Carlo Q^pi at one environment state: rollout j of action a starts from a clone reset
/// with StreamSeed(seed, j) and set to `state` (Environment::SetState), takes a, then samples
/// pi until termination, truncation (the clone's own time limit, counted from the reset) or
/// `horizon` steps; Q(a) is the mean discounted return sum_t gamma^t r_t over the rollouts, with
/// common random numbers across actions (rollout j of every action draws from the same stream).
struct MonteCarloQOptions {
  int rollouts = 20;    ///< >= 1
  double gamma = 0.99;  ///< in [0, 1)
  int horizon = 1000;   ///< >= 1 steps per rollout
  std::uint64_t seed = 0;
};
struct MonteCarloQResult {
  Eigen::VectorXd q;         ///< A values
  Eigen::VectorXd stderror;  ///< standard error of each mean (sample std / sqrt(rollouts))
};
MonteCarloQResult MonteCarloQ(const StochasticPolicy& policy, const Environment& environment,
                              const Eigen::Ref<const Eigen::VectorXd>& state,
                              const MonteCarloQOptions& options);

}  // namespace rkhs::rl
