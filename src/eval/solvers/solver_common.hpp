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
  /// GMRES: compute IterativeOutcome::condition_lower_bound (an SVD of each cycle's <= restart
  /// square triangular factor).
  bool estimate_condition = false;
  /// GMRES with estimate_condition: stop after the restart cycle whose condition lower bound
  /// exceeds this (0: never), as the caller will refuse the solve anyway.
  double stop_above_condition = 0.0;
  /// kgd (Richardson): every this many steps (0: never), extrapolate the residual's rate over
  /// the last such window to the tolerance and stop (kMaxIterations) when the steps it predicts
  /// exceed max_matvecs.
  int extrapolate_every = 0;
};

struct IterativeOutcome {
  int matvecs = 0;
  int iterations = 0;            ///< solver steps (KGD steps, Arnoldi steps, BiCGSTAB half-steps)
  double relative_residual = 0;  ///< ||b - A x|| / ||b|| of the returned x, recomputed
  bool converged = false;        ///< termination == kConverged
  /// GMRES with estimate_condition: max over restart cycles of sigma_max / sigma_min of the
  /// Arnoldi Hessenberg H = V_{j+1}^T A V_j (a compression of A, so sigma_max(H) <= sigma_max(A)
  /// and sigma_min(H) >= sigma_min(A)): a lower bound on A's 2-norm condition number, exact
  /// once the Krylov space is A's whole space. 0 if not computed.
  double condition_lower_bound = 0;
  /// Richardson with extrapolate_every: the steps the observed rate predicts for the tolerance
  /// at the last check (0 if never checked); the run stopped early iff stopped_early.
  double extrapolated_steps = 0;
  bool stopped_early = false;
  /// kConverged, kMaxIterations (the cap), kRefusedDivergent (kgd's residual growth) or
  /// kNumericalFailure (non-finite values, breakdown, stagnation).
  Termination termination = Termination::kNumericalFailure;
  std::string message;
};

/// b = 0 has the exact solution x = 0: sets x and a converged outcome and returns true.
bool HandleZeroRightHandSide(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::VectorXd& x,
                             IterativeOutcome& out);

}  // namespace rkhs::eval::internal
