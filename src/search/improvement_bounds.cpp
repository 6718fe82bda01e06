// The CPI / USPI / TRPO / CPO improvement bounds; see the header.
#include "rkhs/search/improvement_bounds.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rkhs/base/error.hpp"

namespace rkhs::search {

ImprovementBounds EvaluateImprovementBounds(const tabular::TabularMdp& mdp,
                                            const Eigen::Ref<const Eigen::MatrixXd>& old_policy,
                                            const Eigen::Ref<const Eigen::MatrixXd>& new_policy) {
  tabular::CheckPolicy(mdp, old_policy);
  tabular::CheckPolicy(mdp, new_policy);
  const double gamma = mdp.gamma;
  const tabular::PolicyValues old_v = tabular::EvaluatePolicy(mdp, old_policy);
  const tabular::PolicyValues new_v = tabular::EvaluatePolicy(mdp, new_policy);
  const Eigen::VectorXd d_old = tabular::DiscountedStateOccupancy(mdp, old_policy);
  const Eigen::VectorXd d_new = tabular::DiscountedStateOccupancy(mdp, new_policy);
  const Eigen::MatrixXd adv = old_v.q.colwise() - old_v.v;  // A'(s, a)
  const Eigen::VectorXd abar = (new_policy.array() * adv.array()).rowwise().sum();

  ImprovementBounds b;
  b.true_improvement = new_v.expected_return - old_v.expected_return;
  b.pdl_improvement = d_new.dot(abar) / (1.0 - gamma);
  b.surrogate = d_old.dot(abar) / (1.0 - gamma);
  b.max_abs_advantage = abar.cwiseAbs().maxCoeff();

  const int S = mdp.num_states, A = mdp.num_actions;
  Eigen::VectorXd tv(S), kl(S);
  double min_ratio = std::numeric_limits<double>::infinity();
  for (int s = 0; s < S; ++s) {
    tv(s) = 0.5 * (new_policy.row(s) - old_policy.row(s)).cwiseAbs().sum();
    double k = 0.0;
    for (int a = 0; a < A; ++a) {
      const double p = new_policy(s, a), q = old_policy(s, a);
      if (q > 0.0) min_ratio = std::min(min_ratio, p / q);
      if (q <= 0.0 && p > 0.0) min_ratio = 0.0;  // pi is no mixture with alpha < 1
      if (p <= 0.0) continue;
      k += q > 0.0 ? p * std::log(p / q) : std::numeric_limits<double>::infinity();
    }
    kl(s) = k;
  }
  b.max_tv = tv.maxCoeff();
  b.mean_tv = d_old.dot(tv);
  b.max_kl = kl.maxCoeff();
  b.mean_kl = d_old.dot(kl);
  b.alpha_cpi = std::clamp(1.0 - min_ratio, 0.0, 1.0);
  const double c = 2.0 * gamma / ((1.0 - gamma) * (1.0 - gamma)) * b.max_abs_advantage;
  b.cpi = b.surrogate - c * b.alpha_cpi;
  b.uspi = b.surrogate - c * b.max_tv;
  b.trpo = b.surrogate - c * std::sqrt(0.5 * b.max_kl);
  b.cpo = b.surrogate - c * b.mean_tv;

  // CPI's guarantee (Kakade & Langford 2002, Corollary 4.2) for the step toward new_policy.
  const Eigen::MatrixXd r = mdp.Rewards();
  b.reward_range = r.maxCoeff() - r.minCoeff();
  b.cpi_policy_advantage = (1.0 - gamma) * (1.0 - gamma) * b.surrogate;
  if (b.cpi_policy_advantage > 0.0 && b.reward_range > 0.0) {
    b.cpi_step_alpha =
        std::min(1.0, (1.0 - gamma) * b.cpi_policy_advantage / (4.0 * b.reward_range));
    b.cpi_guarantee = b.cpi_policy_advantage * b.cpi_policy_advantage /
                      (8.0 * b.reward_range * (1.0 - gamma));
    const Eigen::MatrixXd mixture = (1.0 - b.cpi_step_alpha) * old_policy + b.cpi_step_alpha * new_policy;
    b.cpi_step_improvement =
        tabular::EvaluatePolicy(mdp, mixture).expected_return - old_v.expected_return;
  }
  return b;
}

}  // namespace rkhs::search
