// Private: kgd — kernel gradient descent / batch kernel TD (DESIGN.md section 3) on a
// LinearOperator A = K + lambda n I - gamma C (stored or matrix-free):
//   beta_{t+1} = beta_t + eta (r - A beta_t),
// i.e. (1 - alpha) beta_t - eta (K beta_t - gamma C beta_t - r) with alpha = lambda n eta. It
// converges iff the spectral radius of I - eta A is below 1: estimated first by power
// iteration, and the solve is refused (or, with kgd_auto_eta, a safe eta is picked) otherwise.
#pragma once

#include <Eigen/Dense>
#include <cstdint>

#include "operator.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "solvers/solver_common.hpp"

namespace rkhs::eval::internal {

/// Richardson iteration x_{t+1} = x_t + eta (b - A x_t), starting from x = 0. One product per
/// step; the true residual is tracked. Stops at the tolerance (kConverged), after max_matvecs
/// steps (kMaxIterations), or when the residual grows past 1e4 ||b|| or turns non-finite
/// (kRefusedDivergent; x is then the iterate of smallest residual, never non-finite).
IterativeOutcome Richardson(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                            double eta, const IterativeOptions& options, Eigen::VectorXd& x);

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

/// The kgd solver of FixedPointKrr::Fit: eta (options.eta, or 1/n), the spectral-radius check
/// with its refusal (kRefusedDivergent, beta = 0) or kgd_auto_eta's safe step, the iteration cap
/// T = c log n, then Richardson. Fills beta (sorted order) and the report's iterations,
/// residual, termination, message, eta, spectral radius and kernel evaluations of the products.
void SolveKernelGd(const LinearOperator& A, const Eigen::VectorXd& rewards, double lambda_n,
                   const FixedPointKrr::Options& options, Eigen::VectorXd& beta, SolveReport& rep);

}  // namespace rkhs::eval::internal
