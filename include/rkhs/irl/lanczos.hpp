// rkhs/irl/lanczos.hpp — the extreme eigenvalues of a symmetric operator given only by its
// products (Lanczos with full reorthogonalization), and the preconditioned conjugate gradients
// the generalized problem and the matrix-free Newton step solve with.
//
// Standard problem A x = lambda x, A symmetric on U = the complement of the orthonormal null
// directions N (every vector is projected by P = I - N N^T). From a pseudo-random unit q_1 in U
// the Krylov basis Q_k = [q_1 .. q_k] of P A P is built by the three-term recurrence
//   w = P A q_j - alpha_j q_j - beta_{j-1} q_{j-1},  alpha_j = q_j^T A q_j,  beta_j = |w|,
//   q_{j+1} = w / beta_j,
// with w orthogonalized against all of Q_k twice (classical Gram-Schmidt, "twice is enough"), so
// Q_k stays orthonormal to round-off and no spurious copies of converged eigenvalues appear. The
// Ritz values theta_i (eigenvalues of the tridiagonal T_k = tridiag(beta, alpha, beta)) approach
// A's extreme eigenvalues from inside first; the residual of Ritz pair (theta_i, Q_k y_i) is
// exactly |beta_k e_k^T y_i| (Paige), and the extreme Ritz value's error is at most that
// residual (and ~ its square over the gap to the next eigenvalue). The iteration stops when both
// extremes have |beta_k e_k^T y| <= tolerance |theta|, when beta_k vanishes (Q_k spans an
// invariant subspace: its Ritz values are exact eigenvalues), or at dim U steps (the whole
// space), or at max_steps (kMaxIterations).
//
// Generalized problem A x = lambda B x, B symmetric positive definite on U: the same recurrence
// on M = B^{-1} A (restricted to U: M v = y in U with P B y = P A v), which is self-adjoint in
// the B-inner product <x, y>_B = x^T B y: alpha_j = q_j^T A q_j, beta_j = |w|_B, the
// reorthogonalization's coefficients q_i^T B w. Only Q_k is stored (k x d doubles, checked
// against the available memory before allocating); each step costs one A product, one B^{-1}
// solve and three B products (the two reorthogonalization passes and |w|_B).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/tabular/termination.hpp"

namespace rkhs::irl {

/// v -> A v for a d-vector.
using VectorOperator = std::function<Eigen::VectorXd(const Eigen::VectorXd&)>;

/// v - N N^T v (N: orthonormal columns; the identity for N with no columns).
Eigen::VectorXd ProjectOut(const Eigen::Ref<const Eigen::MatrixXd>& null_directions,
                           const Eigen::Ref<const Eigen::VectorXd>& v);

struct LanczosOptions {
  /// Lanczos steps cap (the stored basis is max_steps x d doubles). Default 300.
  int max_steps = 300;
  /// Both extreme Ritz values converged when |beta_k e_k^T y| <= tolerance |theta|. Default
  /// 1e-8: the eigenvalues' own error is then ~1e-16 relative or at most 1e-8.
  double tolerance = 1e-8;
  /// The start vector's pseudo-random entries.
  std::uint64_t seed = 1;
  /// Keys max_steps, tolerance, seed.
  static const base::OptionSchema<LanczosOptions>& Schema();
  bool IsValid(std::string* why) const;
};

struct LanczosReport {
  /// kConverged: both extremes to the tolerance (or an invariant subspace / all of U reached);
  /// kMaxIterations: max_steps used up; kNumericalFailure: a non-finite product, or B not
  /// positive definite along the basis.
  tabular::Termination termination = tabular::Termination::kNumericalFailure;
  int steps = 0;
  Eigen::VectorXd ritz_values;  ///< ascending, the eigenvalues of T_k
  Eigen::VectorXd residuals;    ///< |beta_k e_k^T y_i| of each Ritz value
  std::string message;
  bool converged() const { return termination == tabular::Termination::kConverged; }
  double lambda_min() const { return ritz_values(0); }
  double lambda_max() const { return ritz_values(ritz_values.size() - 1); }
  /// The Ritz values (ascending) converged to `tolerance` (residual <= tolerance |theta|), and
  /// the two extremes whether converged or not.
  Eigen::VectorXd ConvergedValues(double tolerance) const;
};

/// The extreme eigenvalues of A on the complement of `null_directions` (d x m, orthonormal; d x 0
/// for none), by the Lanczos iteration of the file comment. With `b` and `solve_b` (both or
/// neither): of the pencil A x = lambda B x, `b` the product B v and `solve_b(r)` the y in U with
/// P B y = P r. Throws rkhs::Error for invalid options ("max_steps = 0: ..."), d < 1, or when the
/// basis would not fit in the available memory (before allocating it).
LanczosReport LanczosExtremeEigenvalues(const VectorOperator& a, Eigen::Index dimension,
                                        const Eigen::Ref<const Eigen::MatrixXd>& null_directions,
                                        const LanczosOptions& options = {},
                                        const VectorOperator& b = {},
                                        const VectorOperator& solve_b = {});

/// What a preconditioned conjugate-gradient solve did.
struct PcgResult {
  Eigen::VectorXd x;
  int products = 0;            ///< products with the operator (the iterations)
  double residual_norm = 0.0;  ///< |P (b - A x)| by the recurrence
  bool converged = false;      ///< residual_norm <= target
  bool breakdown = false;      ///< p^T A p <= 0 or non-finite (x kept: the iterate before it)
};

/// Conjugate gradients on P A x = P b over U (the complement of `null_directions`, d x 0 for
/// none) from x = 0, preconditioned by P diag(diagonal)^{-1} P (entries below 1e-12 of the
/// largest raised to it: directions without weight carry no curvature), stopped after
/// the first iteration with |residual| <= target (an absolute bound) or at max_iterations
/// products.
PcgResult PreconditionedConjugateGradient(const VectorOperator& a,
                                          const Eigen::Ref<const Eigen::VectorXd>& diagonal,
                                          const Eigen::Ref<const Eigen::VectorXd>& b, double target,
                                          int max_iterations,
                                          const Eigen::Ref<const Eigen::MatrixXd>& null_directions);

}  // namespace rkhs::irl
