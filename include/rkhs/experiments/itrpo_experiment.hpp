// rkhs/experiments/itrpo_experiment.hpp — the experiment kind "itrpo": one iTRPO run
// (rkhs::search::Itrpo, the implicit trust-region actor-critic with replay) on an environment of
// the registry. Its config has [experiment] (kind, name, seed), [env] as the ppo kind, [itrpo]
// (every Itrpo::Options field but the seed) and [training] stop_patience, as the trpo kind.
// metrics.csv carries the ppo kind's columns (step_size nan, kl the mean KL(pi || pi_beta) on
// the minibatches; the RKHS-only columns nan) plus the update's figures
// (search::ItrpoMetricsTable); policy.bin is the actor (kind "ppo-clip-mlp", `rkhs eval` reads it).
#pragma once

#include <cstdint>

#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/search/itrpo.hpp"

namespace rkhs::experiments {

struct ItrpoRunOptions {
  std::uint64_t seed = 0;          ///< experiment.seed: the trainer's one seed
  search::Itrpo::Options trainer;  ///< itrpo.*
  /// training.stop_patience: stop once the training mean return has been >= the threshold for
  /// this many consecutive iterations (rl::EarlyStopOnReturn); 0: run the whole budget.
  int stop_patience = 0;
  /// training.stop_on_eval: count the evaluations (eval_return, every eval_every iterations)
  /// instead of the training mean; iterations without one neither count nor reset the run.
  bool stop_on_eval = false;

  static const base::OptionSchema<ItrpoRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

ExperimentKind ItrpoExperimentKind();

}  // namespace rkhs::experiments
