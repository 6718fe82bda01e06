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
};

/// Evaluates every quantity above. Throws rkhs::Error for invalid policies (CheckPolicy).
ImprovementBounds EvaluateImprovementBounds(const tabular::TabularMdp& mdp,
                                            const Eigen::Ref<const Eigen::MatrixXd>& old_policy,
                                            const Eigen::Ref<const Eigen::MatrixXd>& new_policy);

}  // namespace rkhs::search
