// Private: iterative solvers on a LinearOperator — Richardson (kernel gradient descent),
// restarted GMRES, BiCGSTAB — and power-iteration spectral estimates.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <string>

#include "operator.hpp"

namespace rkhs::eval::internal {

struct IterativeOptions {
  double tolerance = 1e-10;  ///< stop when ||b - A x|| <= tolerance ||b||
  int max_matvecs = 1000;    ///< cap on products with A (the residual checks included)
  int restart = 50;          ///< GMRES restart length
};

struct IterativeOutcome {
  int matvecs = 0;
  int iterations = 0;            ///< solver steps (KGD steps, Arnoldi steps, BiCGSTAB half-steps)
  double relative_residual = 0;  ///< ||b - A x|| / ||b|| of the returned x, recomputed
  bool converged = false;
  std::string message;
};

/// Kernel gradient descent / Richardson: x_{t+1} = x_t + eta (b - A x_t), starting from x = 0.
/// One product per step; the true residual is tracked. Stops at the tolerance, after
/// max_matvecs steps, or when the residual grows past 1e4 ||b|| or turns non-finite (divergence;
/// x is then the iterate of smallest residual, never non-finite).
IterativeOutcome Richardson(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                            double eta, const IterativeOptions& options, Eigen::VectorXd& x);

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

/// Power-iteration estimate of the spectral radius of B = I - eta A: x_{k+1} = B x_k / |B x_k|
/// from a seeded Gaussian start; the estimate is the geometric mean of the growth factors
/// |B x_k| over the second half of the `iterations` steps, i.e. (|B^K x_0| / |B^{K/2} x_0|)^{2/K}.
/// By Gelfand's formula this tends to rho(B) also when the dominant eigenvalues are a complex
/// pair (where the iterate itself does not converge), at a rate set by the gap to the next
/// eigenvalue modulus; near-ties make it an underestimate, which is why the KGD iteration also
/// watches its residual for growth. Returns +inf when the iteration overflows. Adds the products
/// used to *matvecs.
double EstimateSpectralRadius(const LinearOperator& A, double eta, int iterations,
                              std::uint64_t seed, int* matvecs);
/// The same estimate for A itself: |mu|_max(A).
double EstimateLargestEigenvalueModulus(const LinearOperator& A, int iterations, std::uint64_t seed,
                                        int* matvecs);

}  // namespace rkhs::eval::internal
