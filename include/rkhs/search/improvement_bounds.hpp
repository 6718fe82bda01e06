// rkhs/search/improvement_bounds.hpp — the policy-improvement lower bounds of seed 003 on a tabular
// MDP, against the exact improvement (docs/design.md §7).
//
// Old policy pi' (the data-generating one), new policy pi; A' = A^{pi'}; the expected advantage
// Abar(s) = sum_a pi(a|s) A'(s, a) = sum_a (pi - pi')(a|s) A'(s, a); d, d' the normalized
// discounted state occupancies of pi, pi' (DiscountedStateOccupancy); J the discounted return.
//   performance difference:  J(pi) - J(pi') = E_{s~d}[Abar(s)] / (1 - gamma)          (exact)
//   surrogate:               L = E_{s~d'}[Abar(s)] / (1 - gamma)
//   J(pi) - J(pi') = L + (mu^T Pi_s - mu^T Pi'_s) Abar  >=  L - D |Abar|_inf,
// with D a bound on |mu^T (Pi_s - Pi'_s)|_1 = |d - d'|_1 / (1 - gamma) (seed 003's slides):
//   CPI   D = 2 alpha gamma / (1 - gamma)^2, pi = (1 - alpha) pi' + alpha pi_g; for an arbitrary
//         pair the smallest such alpha, alpha* = 1 - min_{s,a} pi(a|s) / pi'(a|s), is used
//   USPI  D = 2 gamma / (1 - gamma)^2 max_s TV(pi(.|s), pi'(.|s))
//   TRPO  D = 2 gamma / (1 - gamma)^2 max_s sqrt(KL(pi || pi')(s) / 2)      (Pinsker)
//   CPO   D = 2 gamma / (1 - gamma)^2 E_{s~d'}[TV(pi(.|s), pi'(.|s))]
// Each D really bounds |d - d'|_1 / (1 - gamma) (|d - d'|_1 <= 2 gamma/(1-gamma) E_{d'}[TV],
// Achiam et al. 2017, Lemma 3; E_{d'} TV <= max TV <= alpha* and TV <= sqrt(KL/2)), so every
// bound is below the true improvement: CPO >= USPI >= max(TRPO, CPI) in tightness order up to the
// TRPO/CPI comparison. KL(pi || pi') is infinite where pi' has a zero pi does not.
//
// CPI's guarantee (Kakade & Langford 2002, "Approximately Optimal Approximate Reinforcement
// Learning", Theorem 4.1 and Corollary 4.2; docs/design.md §7): not a bound on the pair
// (pi', pi) but on the conservative step that mixes pi in. With pi as the target policy,
//   policy advantage  AA = (1 - gamma) E_{s~d'}[Abar(s)] = (1 - gamma)^2 L
//                     (K&L's A_{pi',mu}(pi) in their normalized values (1 - gamma) V; the
//                     seed's mu^T Pi' Pi A with mu^T Pi' = d', Pi = pi, A = A' normalized)
//   step              alpha = (1 - gamma) AA / (4 R),  pi_alpha = (1 - alpha) pi' + alpha pi
//   guarantee         J(pi_alpha) - J(pi') >= AA^2 / (8 R (1 - gamma))   (= (1-gamma)^3 L^2 / (8 R))
// when AA > 0 (no step and a zero guarantee otherwise). K&L assume rewards in [0, R]; shifting
// every reward by a constant changes neither A' nor J differences, so R = max r - min r (the
// reward range) meets it. K&L's guarantee AA^2 / (8R) is on eta = (1 - gamma) J, hence the
// 1 / (1 - gamma) in J's units.
#pragma once

#include <Eigen/Dense>

#include "rkhs/tabular/mdp.hpp"

namespace rkhs::search {

struct ImprovementBounds {
  double true_improvement = 0.0;  ///< J(pi) - J(pi') from two exact evaluations
  double pdl_improvement = 0.0;   ///< E_d[Abar] / (1 - gamma), the identity's right side
  double surrogate = 0.0;         ///< L
  double cpi = 0.0, uspi = 0.0, trpo = 0.0, cpo = 0.0;  ///< the lower bounds
  double max_tv = 0.0, mean_tv = 0.0;                   ///< max_s and E_{d'} of TV(pi, pi')(s)
  double max_kl = 0.0, mean_kl = 0.0;                   ///< max_s and E_{d'} of KL(pi || pi')(s)
  double alpha_cpi = 0.0;                               ///< alpha*
  double max_abs_advantage = 0.0;                       ///< |Abar|_inf
  // CPI's guarantee for the conservative step toward pi (the header's second part):
  double reward_range = 0.0;          ///< R = max r(s, a) - min r(s, a)
  double cpi_policy_advantage = 0.0;  ///< AA = (1 - gamma)^2 L
  double cpi_step_alpha = 0.0;        ///< alpha = (1 - gamma) AA / (4 R); 0 when AA <= 0
  double cpi_guarantee = 0.0;         ///< AA^2 / (8 R (1 - gamma)); 0 when AA <= 0
  double cpi_step_improvement = 0.0;  ///< J(pi_alpha) - J(pi'), exact
};

/// Evaluates every quantity above. Throws rkhs::Error for invalid policies (CheckPolicy).
ImprovementBounds EvaluateImprovementBounds(const tabular::TabularMdp& mdp,
                                            const Eigen::Ref<const Eigen::MatrixXd>& old_policy,
                                            const Eigen::Ref<const Eigen::MatrixXd>& new_policy);

}  // namespace rkhs::search
