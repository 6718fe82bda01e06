// Private: what the solvers of src/eval/solvers/ share — the number format of their messages,
// the verdict of a direct solve, and the options and outcome of the iterative solvers.
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/eval/solve_report.hpp"

namespace rkhs::eval::internal {

/// v with 3 significant digits (the figures of report messages).
std::string Sci(double v);

/// The verdict of a direct solve (lu, sparse-lu, nystrom) from rep.condition_estimate,
/// rep.relative_residual and the coefficients x: kNumericalFailure if anything is non-finite,
/// kRefusedIllConditioned above max_condition, else kConverged; sets rep.message.
void JudgeDirectSolve(const Eigen::VectorXd& x, double max_condition, SolveReport& rep);

struct IterativeOptions {
  double tolerance = 1e-10;  ///< stop when ||b - A x|| <= tolerance ||b||
  int max_matvecs = 1000;    ///< cap on products with A (the residual checks included)
  int restart = 50;          ///< GMRES restart length
};

struct IterativeOutcome {
  int matvecs = 0;
  int iterations = 0;            ///< solver steps (KGD steps, Arnoldi steps, BiCGSTAB half-steps)
  double relative_residual = 0;  ///< ||b - A x|| / ||b|| of the returned x, recomputed
  bool converged = false;        ///< termination == kConverged
  /// kConverged, kMaxIterations (the cap), kRefusedDivergent (kgd's residual growth) or
  /// kNumericalFailure (non-finite values, breakdown, stagnation).
  Termination termination = Termination::kNumericalFailure;
  std::string message;
};

/// b = 0 has the exact solution x = 0: sets x and a converged outcome and returns true.
bool HandleZeroRightHandSide(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::VectorXd& x,
                             IterativeOutcome& out);

}  // namespace rkhs::eval::internal
