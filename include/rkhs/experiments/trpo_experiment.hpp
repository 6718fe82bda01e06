// rkhs/experiments/trpo_experiment.hpp — the experiment kind "trpo": one TRPO run
// (rkhs::search::Trpo on the MLPs of PPO-clip) on an environment of the registry. Its config has
// [experiment] (kind, name, seed), [env] as the ppo kind, [trpo] (every Trpo::Options field but
// the seed) and [training] stop_patience, as the ppo-clip kind. metrics.csv carries the ppo
// kind's columns (step_size the multiple of the CG direction taken, kl the accepted step's mean
// KL; the RKHS-only columns are nan) plus the line search's, CG's and the value fit's figures
// (search::TrpoMetricsTable); policy.bin is the actor (kind "ppo-clip-mlp", `rkhs eval` reads it).
#pragma once

#include <cstdint>

#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/search/trpo.hpp"

namespace rkhs::experiments {

struct TrpoRunOptions {
  std::uint64_t seed = 0;         ///< experiment.seed: the trainer's one seed
  search::Trpo::Options trainer;  ///< trpo.*
  /// training.stop_patience: stop once the training mean return has been >= the threshold for
  /// this many consecutive iterations (rl::EarlyStopOnReturn); 0: run the whole budget.
  int stop_patience = 0;
  /// training.stop_on_eval: count the evaluations (eval_return, every eval_every iterations)
  /// instead of the training mean; iterations without one neither count nor reset the run.
  bool stop_on_eval = false;

  static const base::OptionSchema<TrpoRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

ExperimentKind TrpoExperimentKind();

}  // namespace rkhs::experiments
