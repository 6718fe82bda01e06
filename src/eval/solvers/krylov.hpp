// Private: the Krylov solvers gmres and bicgstab on a LinearOperator (stored or matrix-free):
// restarted GMRES and BiCGSTAB.
#pragma once

#include <Eigen/Dense>

#include "operator.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "solvers/solver_common.hpp"

namespace rkhs::eval::internal {

/// Restarted GMRES(m) from x = 0: Arnoldi with modified Gram-Schmidt and one
/// re-orthogonalization pass, Givens rotations; the true residual is recomputed at every restart
/// and at the end. `basis` is an n x (m + 1) workspace, resized if needed (kept across calls).
IterativeOutcome Gmres(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                       const IterativeOptions& options, Eigen::VectorXd& x, Eigen::MatrixXd& basis);

/// BiCGSTAB (van der Vorst 1992) from x = 0, restarted with a fresh shadow residual on
/// breakdown and with residual replacement when the recurrence residual has converged but the
/// true one has not.
IterativeOutcome Bicgstab(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                          const IterativeOptions& options, Eigen::VectorXd& x);

/// The gmres and bicgstab solvers of FixedPointKrr::Fit (options.solver selects): the cap is
/// options.max_iterations products, or 1000. Fills beta (sorted order) and the report's
/// iterations (products), residual, termination, message and kernel evaluations of the products;
/// returns the outcome (with GMRES's condition_lower_bound when estimate_condition, and then
/// GMRES stops once that bound exceeds options.max_condition).
/// With `preconditioner` (an operator applying P^-1): right preconditioning, the method runs on
/// A P^-1 u = r and beta = P^-1 u, so its residual is the true one, ||r - A beta||; the
/// products counted are products with A, the applications go to rep.preconditioner_applies.
IterativeOutcome SolveKrylov(const LinearOperator& A, const Eigen::VectorXd& rewards,
                             const FixedPointKrr::Options& options, Eigen::MatrixXd& basis,
                             Eigen::VectorXd& beta, SolveReport& rep,
                             bool estimate_condition = false,
                             const LinearOperator* preconditioner = nullptr);

/// gmres / bicgstab with matrix_free_precision = single: mixed-precision iterative refinement.
/// From beta = 0, repeatedly solve A_single d = r (the Krylov method of options.solver on the
/// single-precision operator, to the relative tolerance clamp(tolerance ||b|| / ||r||,
/// floor, 0.5) with floor 1e-7 for GMRES and 1e-6 for BiCGSTAB), beta += d, and r = b - A_exact
/// beta with the double-precision operator, until
/// ||r|| <= tolerance ||b|| (converged), the product cap (max-iterations), 10 refinements or a
/// refinement that does not halve ||r|| (numerical-failure: the single operator's error, about
/// 1e-6 relative per product, times the condition number limits the attainable residual).
/// The report's iterations count both kinds of products; relative_residual is the double one,
/// single_precision_residual ||b - A_single beta|| / ||b||. With `preconditioner`, every inner
/// solve is right-preconditioned by it (on A_single P^-1, as in SolveKrylov); the refinement
/// against the double operator is unchanged.
void SolveKrylovMixed(const LinearOperator& single, const LinearOperator& exact,
                      const Eigen::VectorXd& rewards, const FixedPointKrr::Options& options,
                      Eigen::MatrixXd& basis, Eigen::VectorXd& beta, SolveReport& rep,
                      const LinearOperator* preconditioner = nullptr);

}  // namespace rkhs::eval::internal
