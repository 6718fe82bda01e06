// rkhs/experiments/irl_experiment.hpp — the experiment kind "irl-tabular": one reward-update run
// of rkhs::irl on a tabular instance whose expert is the soft-optimal policy of the instance's
// reward (seed 000's two-state experiment). metrics.csv has one row per reward update
// (iteration, dual, gap = G(theta_i) - G*, gradient_norm, step, kl, wall_seconds); summary.json
// adds rule, step, g_star, iterations_to_tol and final_gap.
#pragma once

#include <cstdint>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/irl/reward_update.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::experiments {

/// The keys of an irl-tabular config (besides experiment.kind and experiment.name).
struct IrlTabularOptions {
  std::uint64_t seed = 0;  ///< experiment.seed: draws the start theta0
  /// mdp.instance: kakade (Kakade's two-state MDP), garnet or gridworld (tabular::MakeInstance).
  std::string instance = "kakade";
  double gamma = 0.9;     ///< mdp.gamma, the discount of every instance
  double beta = 1.0;      ///< mdp.beta, the dual's KL weight
  double initial0 = 0.5;  ///< mdp.initial0: kakade's mu0(state 0)
  /// mdp.states, mdp.actions, mdp.branching, mdp.mdp_seed (garnet); its gamma is mdp.gamma.
  tabular::GarnetOptions garnet;
  int width = 5;          ///< mdp.width (gridworld)
  int height = 5;         ///< mdp.height (gridworld)
  /// start.scale: theta0 = scale * N(0, I) from the run's seed (0: theta0 = 0). Default 2: start
  /// points of the size of the two-state rewards (1, 2).
  double start_scale = 2.0;
  /// search.best_step: run the step grid search (irl::SearchBestStep) and keep its best run;
  /// false: the given update.step.
  bool best_step = true;
  irl::RewardUpdateOptions update;  ///< update.*

  static const base::OptionSchema<IrlTabularOptions>& Schema();
  bool IsValid(std::string* why) const;
  /// The instance's options, mdp.gamma copied into each instance's discount.
  tabular::InstanceOptions Instance() const;
};

/// The registry entry of kind "irl-tabular".
ExperimentKind IrlTabularExperimentKind();

}  // namespace rkhs::experiments
