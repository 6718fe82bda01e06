// rkhs/experiments/ppo_clip_experiment.hpp — the experiment kind "ppo-clip": one PPO-clip run
// (rkhs::search::PpoClip, CleanRL's defaults) on an environment of the registry. Its config has
// [experiment] (kind, name, seed), [env] as the ppo kind, [ppo_clip] (every PpoClip::Options
// field but the seed) and [training] stop_patience. metrics.csv carries the ppo kind's columns
// (step_size is the learning rate, kl PPO's approximate KL; the RKHS-only columns are nan) plus
// clip_fraction, explained_variance and the loss terms, so both kinds plot on one figure.
#pragma once

#include <cstdint>

#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::experiments {

struct PpoClipRunOptions {
  std::uint64_t seed = 0;           ///< experiment.seed: the trainer's one seed
  search::PpoClip::Options trainer;  ///< ppo_clip.*
  /// training.stop_patience: stop once the training mean return has been >= the threshold for
  /// this many consecutive iterations (rl::EarlyStopOnReturn); 0: run the whole budget.
  int stop_patience = 0;
  /// training.stop_on_eval: count the evaluations (eval_return, every eval_every iterations)
  /// instead of the training mean; iterations without one neither count nor reset the run.
  bool stop_on_eval = false;

  static const base::OptionSchema<PpoClipRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

ExperimentKind PpoClipExperimentKind();

}  // namespace rkhs::experiments
