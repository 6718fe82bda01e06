// rkhs/experiments/search_experiment.hpp — the experiment kinds of rkhs::search's entropy-
// regularized family (seed 003, seed 002; docs/design.md §7):
//   reps / more          episodic search with a Gaussian search distribution on [objective]
//                        (quadratic, rosenbrock, or env: a linear policy's return on [env]);
//                        [search] holds search::EpisodicSearchOptions but algorithm and seed.
//                        metrics.csv: the ppo kind's columns (eval_return = R(mu), mean_return
//                        the samples' mean, kl the Gaussian KL reached) plus evaluations,
//                        distance, dual_kl, entropy, entropy_loss, eta, omega, model_r2, ...
//   improvement-bounds   random policy pairs on a Garnet MDP: one metrics row per pair with the
//                        true improvement and the CPI / USPI / TRPO / CPO bounds, and CPI's
//                        guarantee for the conservative step toward the pair's new policy
//                        with that step's true improvement
//   implicit-trust-vi    BRAC-VI and its trust-region form on a Garnet MDP (exact, or an
//                        empirical MDP from offline data of a behaviour policy): per iteration
//                        the policy gap between the forms, the distance to Corollary 2's limit,
//                        the soft suboptimality with Theorem 2's bound, the true return.
#pragma once

#include <cstdint>

#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::experiments {

enum class SearchObjective { kQuadratic, kRosenbrock, kEnv };
constexpr auto EnumNamesOf(SearchObjective) {
  return base::EnumTable<SearchObjective, 3>{"search objective",
                                             {{{SearchObjective::kQuadratic, "quadratic"},
                                               {SearchObjective::kRosenbrock, "rosenbrock"},
                                               {SearchObjective::kEnv, "env"}}}};
}

struct SearchRunOptions {
  std::uint64_t seed = 0;  ///< experiment.seed: the sample stream and the episodes
  SearchObjective objective = SearchObjective::kQuadratic;  ///< objective.name
  int dim = 10;                                             ///< objective.dim (functions)
  double condition = 100.0;                                 ///< objective.condition (quadratic)
  std::uint64_t rotation_seed = 1;  ///< objective.rotation_seed (quadratic; fixed across seeds)
  int episodes = 1;                 ///< objective.episodes per evaluation (env)
  int report_episodes = 10;         ///< objective.report_episodes for R(mu) (env)
  search::EpisodicSearchOptions search;  ///< search.*

  static const base::OptionSchema<SearchRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// [mdp] of the tabular kinds: a Garnet MDP (tabular::GarnetOptions' keys), by default 20 states,
/// 4 actions, branching 3, gamma 0.9, mdp_seed 0.
constexpr tabular::GarnetOptions kSearchGarnetDefaults{.num_states = 20, .num_actions = 4};

struct BoundsRunOptions {
  std::uint64_t seed = 0;
  tabular::GarnetOptions mdp = kSearchGarnetDefaults;  ///< mdp.*
  int pairs = 400;
  double min_step = 0.01, max_step = 3.0;  ///< logit step sizes, log-spaced over the pairs
  static const base::OptionSchema<BoundsRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

struct ImplicitViRunOptions {
  std::uint64_t seed = 0;  ///< offline data and the initial Q / pi
  tabular::GarnetOptions mdp = kSearchGarnetDefaults;  ///< mdp.*
  double alpha = 1.0, tau = 0.1;
  int iterations = 300;
  /// Behaviour policy (1 - eps) pi* + eps uniform (pi* optimal on the true MDP).
  double behaviour_epsilon = 0.3;
  int transitions = 0;  ///< offline data set size; 0: run on the true MDP with the true pi_beta
  double smoothing = 0.1;
  double unseen_reward = 0.0;
  static const base::OptionSchema<ImplicitViRunOptions>& Schema();
  bool IsValid(std::string* why) const;
};

ExperimentKind RepsExperimentKind();
ExperimentKind MoreExperimentKind();
ExperimentKind ImprovementBoundsExperimentKind();
ExperimentKind ImplicitTrustViExperimentKind();

}  // namespace rkhs::experiments
