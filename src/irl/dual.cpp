// The MaxEnt-IRL dual G(theta) and its gradient.
#include "rkhs/irl/dual.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/features.hpp"

namespace rkhs::irl {

const base::OptionSchema<DualOptions>& DualOptions::Schema() {
  using O = DualOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest("soft", &O::soft, tabular::SoftValueOptions::Schema())
          .Nest("occupancy", &O::occupancy, tabular::OccupancyOptions::Schema());
  return schema;
}

bool DualOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

DualOptions DualOptions::Exact(double tolerance) {
  DualOptions o;
  o.soft.method = tabular::SoftValueMethod::kPolicyIteration;
  o.soft.tolerance = tolerance;
  return o;
}

DualEvaluation EvaluateDual(const tabular::TabularMdp& mdp,
                            const Eigen::Ref<const Eigen::VectorXd>& theta,
                            const DualOptions& options, const Eigen::VectorXd* warm_start,
                            tabular::OccupancySolver* occupancy_solver,
                            const Eigen::VectorXd* warm_occupancy) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("dual: " + why);
  DualEvaluation e;
  e.theta = theta;
  e.rewards = RewardsOf(mdp, theta);
  e.values = SolveSoftValues(mdp, e.rewards, options.soft, warm_start, occupancy_solver);
  if (!e.values.report.converged()) {
    throw Error("soft values did not converge: " + e.values.report.BriefReport());
  }
  const auto t0 = std::chrono::steady_clock::now();
  e.state_occupancy = occupancy_solver != nullptr ? occupancy_solver->SolveState(e.values.policy)
                                                  : tabular::DiscountedStateOccupancy(
                                                        mdp, e.values.policy, options.occupancy,
                                                        warm_occupancy, &e.occupancy_sweeps);
  e.occupancy_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  e.occupancy = e.state_occupancy.asDiagonal() * e.values.policy;
  e.agent_features = FeatureExpectation(mdp, e.occupancy);
  if (mdp.expert_occupancy.size() == 0) return e;

  // beta log sum_{rhoE > 0} rhoE exp(-r / beta), shifted by the largest exponent.
  const double beta = mdp.beta;
  const Eigen::MatrixXd& rho_e = mdp.expert_occupancy;
  double m = -std::numeric_limits<double>::infinity();
  for (int s = 0; s < mdp.num_states; ++s)
    for (int a = 0; a < mdp.num_actions; ++a)
      if (rho_e(s, a) > 0.0) m = std::max(m, -e.rewards(s, a) / beta);
  e.target_occupancy = Eigen::MatrixXd::Zero(mdp.num_states, mdp.num_actions);
  double z = 0.0;
  for (int s = 0; s < mdp.num_states; ++s) {
    for (int a = 0; a < mdp.num_actions; ++a) {
      if (rho_e(s, a) <= 0.0) continue;
      const double w = rho_e(s, a) * std::exp(-e.rewards(s, a) / beta - m);
      e.target_occupancy(s, a) = w;
      z += w;
    }
  }
  e.target_occupancy /= z;
  e.has_dual = true;
  e.dual = (1.0 - mdp.gamma) * mdp.initial.dot(e.values.v) + beta * (m + std::log(z));
  e.target_features = FeatureExpectation(mdp, e.target_occupancy);
  e.gradient = e.agent_features - e.target_features;
  return e;
}

bool UsesSparseOccupancy(const tabular::TabularMdp& mdp, const DualOptions& options) {
  const tabular::OccupancyMethod m = options.occupancy.method;
  return m == tabular::OccupancyMethod::kUmfpack ||
         (m == tabular::OccupancyMethod::kAuto &&
          mdp.num_states > options.occupancy.dense_max_states);
}

double MeanPolicyKl(const Eigen::Ref<const Eigen::VectorXd>& state_weights,
                    const Eigen::Ref<const Eigen::MatrixXd>& log_pi,
                    const Eigen::Ref<const Eigen::MatrixXd>& log_pi_ref) {
  double kl = 0.0;
  for (Eigen::Index s = 0; s < log_pi.rows(); ++s) {
    double ks = 0.0;
    for (Eigen::Index a = 0; a < log_pi.cols(); ++a) {
      const double p = std::exp(log_pi(s, a));
      if (p > 0.0) ks += p * (log_pi(s, a) - log_pi_ref(s, a));
    }
    kl += state_weights(s) * std::max(ks, 0.0);
  }
  return kl;
}

}  // namespace rkhs::irl
