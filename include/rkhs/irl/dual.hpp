// rkhs/irl/dual.hpp — the Lagrangian dual of MaxEnt IRL by reverse-KL occupancy matching
// (seed 000, Arenz et al. 2016; docs/design.md §6), for r = theta . psi:
//
//   G(theta)   = (1 - gamma) E_mu0[V] + beta log E_rhoE[exp(-r / beta)]
//   grad G     = E_rho_pi[psi] - E_rho_hat[psi],   rho_hat = rho_E exp(-r / beta) /
//   E_rhoE[exp(-r/beta)]
//
// with V the soft value function and rho_pi the normalized discounted occupancy of the
// soft-optimal policy of r. G is convex, invariant to adding a constant to r, and minimal where
// rho_pi = rho_hat. The log E_rhoE[.] is a log-sum-exp over the support of rho_E (stable for
// rewards of any scale).
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"
#include "rkhs/tabular/soft_values.hpp"

namespace rkhs::irl {

/// How G and its gradient are evaluated: the soft value solve and the occupancy solve.
struct DualOptions {
  tabular::SoftValueOptions soft;       ///< keys soft.*
  tabular::OccupancyOptions occupancy;  ///< keys occupancy.*
  /// Keys soft.method, soft.tolerance, soft.max_iterations, occupancy.method,
  /// occupancy.dense_max_states.
  static const base::OptionSchema<DualOptions>& Schema();
  bool IsValid(std::string* why) const;

  /// G to round-off: the soft values by policy iteration to `tolerance` (sup-norm on V), the
  /// occupancy solver's default. What the expert, Newton's G* and the tests' references use.
  static DualOptions Exact(double tolerance = 1e-13);
};

/// Everything evaluated at one theta.
struct DualEvaluation {
  Eigen::VectorXd theta;            ///< d
  Eigen::MatrixXd rewards;          ///< S x A, theta . psi
  tabular::SoftValues values;       ///< V, Q, the soft-optimal policy and the solve's report
  Eigen::VectorXd state_occupancy;  ///< S, rho_pi(s)
  Eigen::MatrixXd occupancy;        ///< S x A, rho_pi(s, a) (sums to 1)
  Eigen::VectorXd agent_features;   ///< d, E_rho_pi[psi]
  double occupancy_seconds = 0.0;   ///< wall time of the occupancy solve
  int occupancy_sweeps = 0;         ///< its sweeps (occupancy.method anderson; else 0)
  /// The rest only when the MDP has an expert occupancy (has_dual).
  bool has_dual = false;
  double dual = 0.0;                 ///< G(theta)
  Eigen::VectorXd gradient;          ///< d, grad G
  Eigen::MatrixXd target_occupancy;  ///< S x A, rho_hat
  Eigen::VectorXd target_features;   ///< d, E_rho_hat[psi]
};

/// Evaluates the soft-optimal policy of theta . psi, its occupancy and (with an expert
/// occupancy) G and grad G. `warm_start` (S, optional) seeds soft value iteration. Throws
/// rkhs::Error for invalid options or theta; a soft value solve that does not converge throws
/// too (its BriefReport in the message), since G would then be wrong by more than the tolerance.
/// `occupancy_solver` (optional, for this mdp) replaces options.occupancy: UMFPACK with its
/// symbolic analysis reused across calls (large MDPs in reward-update loops).
/// `warm_occupancy` (S, optional): the iterative occupancy solve's start (occupancy.method
/// anderson; loops pass the previous evaluation's state_occupancy).
DualEvaluation EvaluateDual(const tabular::TabularMdp& mdp,
                            const Eigen::Ref<const Eigen::VectorXd>& theta,
                            const DualOptions& options = {},
                            const Eigen::VectorXd* warm_start = nullptr,
                            tabular::OccupancySolver* occupancy_solver = nullptr,
                            const Eigen::VectorXd* warm_occupancy = nullptr);

/// True when options.occupancy sends this MDP to UMFPACK (method umfpack, or auto beyond
/// dense_max_states): then loops should reuse one tabular::OccupancySolver.
bool UsesSparseOccupancy(const tabular::TabularMdp& mdp, const DualOptions& options);

/// E_s~rho(s) KL(pi(.|s) || pi_ref(.|s)) in nats, from log-policies (S x A) and state weights.
double MeanPolicyKl(const Eigen::Ref<const Eigen::VectorXd>& state_weights,
                    const Eigen::Ref<const Eigen::MatrixXd>& log_pi,
                    const Eigen::Ref<const Eigen::MatrixXd>& log_pi_ref);

}  // namespace rkhs::irl
