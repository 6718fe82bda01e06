// rkhs/tabular/occupancy_solver.hpp — repeated occupancy solves on one MDP (reward-update loops,
// docs/design.md §6): (I - gamma P_pi^T) rho = (1 - gamma) mu0 by UMFPACK with the symbolic
// analysis done once (Eigen's analyzePattern / factorize split). The sparsity pattern of
// I - gamma P_pi^T is taken from P summed over all actions, with explicit zeros where
// pi(a | s) = 0, so it does not depend on pi: every Solve is a numeric factorization only.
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

  /// The state occupancy rho(s) (S) of pi (S x A, checked by CheckPolicy). Throws rkhs::Error
  /// if the numeric factorization fails.
  Eigen::VectorXd SolveState(const Eigen::Ref<const Eigen::MatrixXd>& pi);

  int factorizations() const { return factorizations_; }
  double analyze_seconds() const { return analyze_seconds_; }
  double factorize_seconds() const { return factorize_seconds_; }  ///< total over Solve calls

 private:
  struct Impl;  // the matrix, its value map and the UMFPACK factorization (private: UMFPACK's
                // headers stay out of consumers)
  const TabularMdp* mdp_;
  std::unique_ptr<Impl> impl_;
  int factorizations_ = 0;
  double analyze_seconds_ = 0.0, factorize_seconds_ = 0.0;
};

}  // namespace rkhs::tabular
