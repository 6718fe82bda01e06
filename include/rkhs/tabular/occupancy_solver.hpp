// rkhs/tabular/occupancy_solver.hpp — repeated sparse solves with the policy matrix of one MDP
// (reward-update loops, docs/design.md §6): M = I - gamma P_pi^T by UMFPACK with the symbolic
// analysis done once (Eigen's analyzePattern / factorize split). The sparsity pattern of M is
// taken from P summed over all actions, with explicit zeros where pi(a | s) = 0, so it does not
// depend on pi: every factorization is a numeric one only. One factorization serves both systems
// of a policy:
//   occupancy   M rho = (1 - gamma) mu0            (SolveState)
//   evaluation  M^T V = (I - gamma P_pi) V = b     (SolveEvaluation: UMFPACK's transposed solve)
// so soft policy iteration (rkhs/tabular/soft_values.hpp), the occupancy solve and the dual's
// Hessian-vector products (two solves each, rkhs/irl/dual_newton_cg.hpp) share one analysis.
#pragma once

#include <Eigen/Dense>
#include <memory>

#include "rkhs/tabular/mdp.hpp"

namespace rkhs::tabular {

class OccupancySolver {
 public:
  /// Analyzes the pattern (UMFPACK symbolic step). `mdp` must outlive the solver.
  explicit OccupancySolver(const TabularMdp& mdp);
  ~OccupancySolver();
  OccupancySolver(const OccupancySolver&) = delete;
  OccupancySolver& operator=(const OccupancySolver&) = delete;

  /// Numeric factorization of I - gamma P_pi^T for pi (S x A, checked by CheckPolicy), unless pi
  /// equals the policy of the current factorization entry for entry (then nothing is done).
  /// Throws rkhs::Error if the factorization fails.
  void Factorize(const Eigen::Ref<const Eigen::MatrixXd>& pi);
  /// True once Factorize has succeeded.
  bool factorized() const;
  /// The policy of the current factorization (S x A; empty before the first).
  const Eigen::MatrixXd& factorized_policy() const;

  /// x with (I - gamma P_pi^T) x = b, pi the factorized policy (b: S).
  Eigen::VectorXd SolveOccupancySystem(const Eigen::Ref<const Eigen::VectorXd>& b) const;
  /// x with (I - gamma P_pi) x = b, pi the factorized policy (b: S): policy evaluation.
  Eigen::VectorXd SolveEvaluation(const Eigen::Ref<const Eigen::VectorXd>& b) const;

  /// The state occupancy rho(s) (S) of pi: Factorize(pi), then the occupancy system with
  /// (1 - gamma) mu0. Throws rkhs::Error if the numeric factorization fails.
  Eigen::VectorXd SolveState(const Eigen::Ref<const Eigen::MatrixXd>& pi);

  int factorizations() const { return factorizations_; }
  int solves() const { return solves_; }
  double analyze_seconds() const { return analyze_seconds_; }
  double factorize_seconds() const { return factorize_seconds_; }  ///< total numeric factorizations
  double solve_seconds() const { return solve_seconds_; }          ///< total triangular solves

 private:
  struct Impl;  // the matrix, its value map and the UMFPACK factorization (private: UMFPACK's
                // headers stay out of consumers)
  const TabularMdp* mdp_;
  std::unique_ptr<Impl> impl_;
  int factorizations_ = 0;
  mutable int solves_ = 0;
  double analyze_seconds_ = 0.0, factorize_seconds_ = 0.0;
  mutable double solve_seconds_ = 0.0;
};

}  // namespace rkhs::tabular
