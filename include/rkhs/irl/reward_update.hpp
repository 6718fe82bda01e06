// rkhs/irl/reward_update.hpp — iterative reward updates for MaxEnt IRL on a tabular MDP (seed
// 000; docs/design.md §6), each followed by the exact soft-optimal policy of the new reward:
//
//   functional    theta <- theta - eps (theta - beta Proj_psi log(rho_E / rho_pi))
//                 (Arenz et al. 2016; mirror descent with the integral FIM, Thm 3.9)
//   vanilla       theta <- theta - alpha grad G
//   natural       the seed's natural gradient (seed 000, "Natural Gradient Descent"): the
//                 steepest descent step of Fisher length eps in the metric M = F(theta), the
//                 Fisher information of the occupancy rho_theta in the reward parameters,
//                   F(theta) = E_rho[grad_theta log rho_theta grad_theta log rho_theta^T]
//                            = (J Psi)^T diag(1 / rho) (J Psi),   J = d rho / d r,
//                   theta <- theta - eps F^+ grad G / sqrt(grad G^T F^+ grad G).
//                 F(theta) is singular beyond the constant shifts: rho depends on r only through
//                 the soft-optimal policy, which potential shaping leaves unchanged, so F
//                 annihilates every shaping direction (S of them for one-hot features) while G
//                 does not; F^+ is the pseudo-inverse (eigenvalues below 1e-9 of the largest
//                 dropped), and the step moves only in the directions that change rho: the
//                 shaping part of theta is never updated, so the iterates stall at G's minimum
//                 on theta0 + (shaping directions)^perp, above G* (tested; numbers in
//                 docs/results/irl_tabular_geometry.md).
//   natural-occupancy  theta <- theta - alpha Cov_rho_pi[psi]^{-1} grad G: the Fisher of the
//                 occupancy's natural parameter phi at the current occupancy (inverse on the
//                 identifiable subspace). Before the seed's form was added this was `natural`.
//   trust-region  the functional direction with the largest eps in (0, max_step] (default 0.5) with
//                 E_{s ~ rho_{i+1}} KL(pi_{i+1}(.|s) || pi_i(.|s)) <= zeta (seed 000, "Bounding
//                 policy MD errors"; docs/design.md §4's KL-targeted step). The 1-D solve is a
//                 bisection on eps (the KL grows with eps along the direction; checked, not
//                 assumed: the accepted step always meets the bound). The write-up's deviation
//                 term K = KL(rho_{i+1}(s) || rho_i(s)) (state occupancies) is recorded for every
//                 rule; its bound K <= gamma / (1 - gamma) E_{rho_{i+1}} KL(pi_{i+1} || pi_i)
//                 <= gamma zeta / (1 - gamma) is checked by the tests.
// `step` is eps, alpha, eps (a Fisher length), alpha, or zeta (nats) respectively. The gap
// G(theta_i) - G* is recorded for i = 0 .. iterations, with G* from MinimizeDualNewton. A grid
// search picks the step that reaches the gap tolerance in the fewest iterations (ties and runs that
// never reach it: the smallest final gap).
#pragma once

#include <Eigen/Dense>
#include <limits>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/irl/dual.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/termination.hpp"

namespace rkhs::irl {

enum class UpdateRule { kFunctional, kVanilla, kNatural, kNaturalOccupancy, kTrustRegion };
constexpr auto EnumNamesOf(UpdateRule) {
  return base::EnumTable<UpdateRule, 5>{"reward update",
                                        {{{UpdateRule::kFunctional, "functional"},
                                          {UpdateRule::kVanilla, "vanilla"},
                                          {UpdateRule::kNatural, "natural"},
                                          {UpdateRule::kNaturalOccupancy, "natural-occupancy"},
                                          {UpdateRule::kTrustRegion, "trust-region"}}}};
}

struct RewardUpdateOptions {
  UpdateRule rule = UpdateRule::kFunctional;
  /// eps (functional; natural: the step's Fisher length), alpha (vanilla, natural-occupancy) or
  /// the KL bound zeta in nats (trust-region).
  /// Default 0.5: a damped functional step (eps = 1 is the fixed-point iteration).
  double step = 0.5;
  /// Reward updates performed (the gap is recorded before the first and after each). Default 40,
  /// the write-up's horizon.
  int iterations = 40;
  /// The gap G - G* counted as converged (iterations_to_tol). Default 1e-8.
  double tolerance = 1e-8;
  /// trust-region: the largest eps considered. Default 0.5, the functional default: near the
  /// optimum the KL bound stops binding, and eps = 1 (the fixed-point iteration) oscillates on
  /// the two-state case (its stable range there is eps < 2 / (beta lambda_max(H^-1 Hbar)) = 0.67).
  double max_step = 0.5;
  /// trust-region: accept eps when zeta (1 - kl_rtol) <= KL(eps) <= zeta. Default 1e-3.
  double kl_rtol = 1e-3;
  /// trust-region: KL evaluations per step (each a soft value and occupancy solve). Default 60.
  int max_kl_evaluations = 60;
  DualOptions dual;  ///< keys dual.*
  /// Keys rule, step, iterations, tolerance, max_step, kl_rtol, max_kl_evaluations, dual.*.
  static const base::OptionSchema<RewardUpdateOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// One reward update (record i: the state after i updates; record 0 is the start).
struct RewardIteration {
  int iteration = 0;
  double dual = 0.0;           ///< G(theta_i)
  double gap = 0.0;            ///< G(theta_i) - G*
  double gradient_norm = 0.0;  ///< |grad G(theta_i)|_2
  double step = 0.0;  ///< the step that produced theta_i (trust-region: eps found); 0 at i = 0
  double kl = 0.0;    ///< E_{rho_i} KL(pi_i || pi_{i-1}); 0 at i = 0
  /// K = KL(rho_i(s) || rho_{i-1}(s)), the state occupancies' KL (the write-up's deviation
  /// term); 0 at i = 0.
  double state_kl = 0.0;
  double seconds = 0.0;  ///< wall time of the update and its solves
  /// The soft value solve of theta_i (the accepted one for trust-region): its sweeps / Newton
  /// steps and wall time, the rest of `seconds` being the occupancy solve and the update.
  int soft_iterations = 0;
  double soft_seconds = 0.0;
  double occupancy_seconds = 0.0;  ///< the occupancy solve of theta_i
  int occupancy_sweeps = 0;        ///< its sweeps (occupancy.method anderson; else 0)
};

struct RewardUpdateReport {
  UpdateRule rule = UpdateRule::kFunctional;
  double step = 0.0;
  double g_star = 0.0;
  /// kConverged if some gap reached the tolerance, kMaxIterations if none did, kDiverged if G
  /// became non-finite or |theta| exceeded 1e12 (the run stops there).
  tabular::Termination termination = tabular::Termination::kMaxIterations;
  int iterations_to_tol = -1;  ///< first i with gap <= tolerance; -1 if none
  std::vector<RewardIteration> records;
  /// trust-region: gamma zeta / (1 - gamma), the write-up's bound on every K (state_kl); NaN
  /// for the other rules.
  double state_kl_bound = std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXd theta;  ///< the last theta
  double seconds = 0.0;
  std::string message;
  std::string BriefReport() const;
};

/// Runs options.iterations updates from theta0 (d). Throws rkhs::Error for invalid input (no
/// expert occupancy, zero occupancies for the functional rules naming the state and action).
RewardUpdateReport RunRewardUpdates(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::VectorXd>& theta0, double g_star,
                                    const RewardUpdateOptions& options = {});

/// The default step grid of a rule: 8 log-spaced steps per decade over [1e-3, 1e3] (functional,
/// vanilla, natural, natural-occupancy) or [1e-5, 10] nats (trust-region).
std::vector<double> DefaultStepGrid(UpdateRule rule);

struct StepSearchResult {
  double best_step = 0.0;
  RewardUpdateReport best;             ///< the run at best_step
  std::vector<double> steps;           ///< the grid
  std::vector<int> iterations_to_tol;  ///< per grid step (-1: never)
  std::vector<double> final_gaps;      ///< per grid step (NaN: diverged)
};

/// Runs every step of `grid` (empty: DefaultStepGrid) and picks the best (see the file comment).
StepSearchResult SearchBestStep(const tabular::TabularMdp& mdp,
                                const Eigen::Ref<const Eigen::VectorXd>& theta0, double g_star,
                                const RewardUpdateOptions& options, std::vector<double> grid = {});

}  // namespace rkhs::irl
