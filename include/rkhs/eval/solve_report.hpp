// rkhs/eval/solve_report.hpp — what a fixed-point KRR solve did: the termination type, why, how
// many iterations, how long (Ceres' Solver::Summary: a status that says whether the result is
// usable, a message, counts, timings and BriefReport()).
#pragma once

#include <Eigen/Core>
#include <limits>
#include <string>

#include "rkhs/base/enum_names.hpp"

namespace rkhs::eval {

/// How a solve ended. Only kConverged gives usable coefficients (SolveReport::converged is
/// exactly `termination == Termination::kConverged`).
enum class Termination {
  /// The solve succeeded: iterative solvers reached the residual tolerance; direct solvers
  /// (lu, sparse-lu, nystrom) factorized a system whose condition estimate is <= max_condition.
  kConverged,
  /// An iterative solver (kgd, gmres, bicgstab, nystrom's GMRES path) used its whole iteration
  /// cap above the tolerance; or kgd, with its automatic cap, refused before iterating
  /// (iterations = 0) because the steps its spectrum estimate predicts for the tolerance
  /// (predicted_iterations) exceed the cap, or stopped early once the residual's observed rate
  /// predicted that (0 < iterations < the cap).
  kMaxIterations,
  /// A direct solver's condition estimate exceeded max_condition (for nystrom's GMRES path: a
  /// lower bound on the 2-norm condition of the whitened system, from the singular values of
  /// GMRES's Hessenberg matrices): the coefficients would carry relative errors up to
  /// cond * 2.2e-16 and are withheld as untrustworthy.
  kRefusedIllConditioned,
  /// kgd only: the estimated spectral radius of its iteration matrix I - eta A is >= 1 (refused
  /// before iterating), or its residual grew past 1e4 ||r|| while iterating (stopped).
  kRefusedDivergent,
  /// The arithmetic broke down: a singular or failed factorization, non-finite coefficients or
  /// residuals, a Krylov breakdown or stagnation.
  kNumericalFailure,
};

constexpr auto EnumNamesOf(Termination) {
  return base::EnumTable<Termination, 5>{
      "termination",
      {{{Termination::kConverged, "converged"},
        {Termination::kMaxIterations, "max-iterations"},
        {Termination::kRefusedIllConditioned, "refused-ill-conditioned"},
        {Termination::kRefusedDivergent, "refused-divergent"},
        {Termination::kNumericalFailure, "numerical-failure"}}}};
}

/// What a solve did. `termination` says how it ended, `converged` whether beta is usable (the
/// two always agree), `message` says why in words.
struct SolveReport {
  std::string solver;  ///< the solver's name (base::EnumName of eval::SolverType), e.g. "gmres"
  int iterations = 0;  ///< iterations (matrix-vector products for Krylov); 0 for direct solvers
  /// ||r - A beta|| / ||r|| of the system actually solved (the projected m x m one for nystrom).
  double relative_residual = std::numeric_limits<double>::quiet_NaN();
  double seconds = 0.0;           ///< wall time of the whole Fit (assembly + solve), seconds
  double assembly_seconds = 0.0;  ///< of which: kernel/system assembly, seconds
  /// How the solve ended. A report that no solve has filled (a Fit that threw on invalid input)
  /// says kNumericalFailure with converged = false and a message saying so.
  Termination termination = Termination::kNumericalFailure;
  bool converged = false;  ///< termination == Termination::kConverged: the coefficients are usable
  std::string message;     ///< why it ended, with the figures behind the verdict
  /// matrix_free_precision = single: ||r - A_single beta|| / ||r|| of the returned beta with the
  /// single-precision operator the Krylov iterations used (relative_residual is the
  /// double-precision one); NaN otherwise.
  double single_precision_residual = std::numeric_limits<double>::quiet_NaN();
  /// Estimate of the 1-norm condition number of the system (direct solvers; nystrom's GMRES
  /// path: a lower bound on its 2-norm condition, see kRefusedIllConditioned), 0 if not
  /// estimated.
  double condition_estimate = 0.0;
  /// kgd: the estimated spectral radius of its iteration matrix; 0 otherwise.
  double spectral_radius = 0.0;
  /// kgd: the steps log(tolerance) / log(spectral_radius) its spectrum estimate predicts for the
  /// tolerance (residual rho^t ||r||), or, when it stopped early while iterating, the steps
  /// extrapolated from the residual's observed rate; 0 when not predicted (no estimate, or
  /// refused as divergent).
  double predicted_iterations = 0.0;
  Eigen::Index nonzeros = 0;  ///< sparse-lu: nonzeros of the system matrix
  /// kgd: the step eta actually used (after kgd_auto_eta); 0 otherwise.
  double eta = 0.0;
  /// nystrom (and preconditioner = nystrom): the number of landmarks m actually used
  /// (min(landmarks, n), less any dropped as dependent); 0 otherwise.
  Eigen::Index landmarks = 0;
  /// gmres / bicgstab: the preconditioner (base::EnumName of eval::Preconditioner: "none" or
  /// "nystrom"); empty for the other solvers.
  std::string preconditioner;
  /// preconditioner = nystrom: its setup (landmarks, Nystrom assembly, LU of the m x m
  /// system), seconds (part of assembly_seconds); 0 otherwise.
  double preconditioner_seconds = 0.0;
  /// preconditioner = nystrom: its applications (one per product with A, plus one per GMRES
  /// restart cycle or refinement for the solution); `iterations` still counts products with A.
  int preconditioner_applies = 0;
  /// sparse-lu: true if UMFPACK's symbolic analysis of the previous Fit was reused (same n and
  /// sparsity pattern); the message says so too.
  bool symbolic_reused = false;
  /// Kernel evaluations k(x, y) performed (assembly plus, matrix-free, every product); for
  /// throughput figures.
  double kernel_evaluations = 0.0;
  /// FitDistributed (nystrom) on several ranks: the sum of the m x m system over the ranks (the
  /// one MPI_Allreduce of m^2 doubles and the m-vector's), seconds, as the rank that reached it
  /// last measured it (the others also wait there for the slowest rank); part of
  /// assembly_seconds. 0 in one process.
  double allreduce_seconds = 0.0;
  /// FitDistributed (nystrom) on several ranks: how long the first rank to reach the sum waited
  /// for the last one (the ranks' imbalance: their rows' share of the work), seconds; 0 in one
  /// process.
  double allreduce_wait_seconds = 0.0;

  /// Sets `termination` and `converged` together (converged iff t == kConverged).
  void SetTermination(Termination t) {
    termination = t;
    converged = t == Termination::kConverged;
  }

  /// One line: solver, termination, iterations, residual, time, message.
  std::string BriefReport() const;
};

}  // namespace rkhs::eval
