// Private: kgd — kernel gradient descent / batch kernel TD (docs/design.md §3) on a
// LinearOperator A = K + lambda n I - gamma C (stored or matrix-free):
//   beta_{t+1} = beta_t + eta (r - A beta_t),
// i.e. (1 - alpha) beta_t - eta (K beta_t - gamma C beta_t - r) with alpha = lambda n eta. It
// converges iff the spectral radius of I - eta A is below 1: estimated first from the Ritz values
// of a short Arnoldi run on A from r, and the solve is refused (or, with kgd_auto_eta, a safe eta
// is picked) otherwise.
#pragma once

#include <Eigen/Dense>
#include <cstdint>

#include "operator.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "solvers/solver_common.hpp"

namespace rkhs::eval::internal {

/// Richardson iteration x_{t+1} = x_t + eta (b - A x_t), starting from x = 0. One product per
/// step; the true residual is tracked. Stops at the tolerance (kConverged), after max_matvecs
/// steps (kMaxIterations; also, with options.extrapolate_every, as soon as the residual's rate
/// over the last window extrapolates past max_matvecs: stopped_early), or when the residual
/// grows past 1e4 ||b|| or turns non-finite (kRefusedDivergent; x is then the iterate of
/// smallest residual, never non-finite).
IterativeOutcome Richardson(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                            double eta, const IterativeOptions& options, Eigen::VectorXd& x);

/// Ritz values of `steps` Arnoldi steps (classical Gram-Schmidt, twice) on A from `start`:
/// estimates of A's extreme eigenvalues (largest modulus, and those nearest the origin) in the
/// Krylov space that Richardson's iterates from `start` live in. `invariant`: the space closed
/// early and the values are eigenvalues. Adds the products used to *matvecs.
struct SpectrumEstimate {
  Eigen::VectorXcd ritz;
  int steps = 0;
  bool invariant = false;
};
SpectrumEstimate EstimateSpectrum(const LinearOperator& A,
                                  const Eigen::Ref<const Eigen::VectorXd>& start, int steps,
                                  int* matvecs);
/// max_i |1 - eta theta_i| over the Ritz values: the estimated spectral radius of I - eta A.
double SpectralRadiusOf(const SpectrumEstimate& estimate, double eta);
/// The eta minimizing SpectralRadiusOf (golden-section search: the function is convex in eta).
double BestStep(const SpectrumEstimate& estimate);

/// The kgd solver of FixedPointKrr::Fit: eta (options.eta, or 1/n), the iteration cap
/// T = c log n, the spectrum check (EstimateSpectrum from r): min Re theta <= 0 refused
/// (kRefusedDivergent), rho >= 1 refused or kgd_auto_eta's best step, predicted steps
/// log(tol) / log(rho) (rep.predicted_iterations) above the automatic cap refused
/// (kMaxIterations, 0 iterations); beta = 0 for every refusal. Then Richardson, which with the
/// automatic cap extrapolates its residual's rate every cap / 10 steps and stops early
/// (kMaxIterations) when the extrapolated count exceeds the cap. Fills beta (sorted order) and
/// the report's iterations, residual, termination, message, eta, spectral radius, predicted
/// iterations and kernel evaluations of the products.
void SolveKernelGd(const LinearOperator& A, const Eigen::VectorXd& rewards, double lambda_n,
                   const FixedPointKrr::Options& options, Eigen::VectorXd& beta, SolveReport& rep);

}  // namespace rkhs::eval::internal
