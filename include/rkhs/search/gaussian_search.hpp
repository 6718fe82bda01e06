// rkhs/search/gaussian_search.hpp — the two entropy-regularized updates of a Gaussian search
// distribution pi(theta) = N(mu, Sigma) over policy parameters (seed 003; docs/design.md §7):
//
// REPS (Deisenroth, Neumann & Peters 2013, section 2.4.3): max E_pi[R] s.t. KL(pi || q) <= eps
// has the solution pi ∝ q exp(R / eta) with eta the minimizer of the dual
//     g(eta) = eta eps + eta log (1/N) sum_i exp(R_i / eta),     eta > 0,
// minimized here by NLopt (LD_MMA with the bound eta >= eta_min). The samples' normalized weights
// w_i ∝ exp(R_i / eta) then have KL(w || uniform) = eps - g'(eta) = eps at an interior minimum;
// the weighted maximum-likelihood Gaussian fit to the samples is the next distribution, whose
// KL to q (the "KL actually reached") is reported beside the weights' KL: it is not eps.
//
// MORE (Abdolmaleki et al. 2015): a quadratic model R_hat of the return fitted by ridge
// regression, then max E_pi[R_hat] s.t. KL(pi || q) <= eps, H(q) - H(pi) <= beta, solved in
// closed form, pi ∝ q^{eta/(eta+omega)} exp(R_hat / (eta + omega)). Everything is computed in
// q's whitened coordinates z = L^{-1}(theta - mu) (Sigma = L L^T), where q = N(0, I) and
// R_hat(z) = z^T A z + b^T z + c; with s = eta + omega and M = eta I - 2A (positive definite)
//     pi = N(M^{-1} b, s M^{-1}),
//     g(eta, omega) = eta eps - omega h + c + (omega d / 2) log 2 pi
//                     - (s / 2) (log|M| - d log s) + (1/2) b^T M^{-1} b,
// h = H(q) - beta the entropy floor. dg/domega = H(pi) - h, dg/deta = eps - KL(pi || q); g is
// convex and is minimized by NLopt (LD_MMA) over eta > max(0, 2 lambda_max(A)), omega >= 0.
#pragma once

#include <Eigen/Dense>
#include <string>

namespace rkhs::search {

/// log(2 pi), of the Gaussian entropies H(N(m, S)) = (d (log 2 pi + 1) + log det S) / 2.
inline constexpr double kLog2Pi = 1.8378770664093453;

/// A Gaussian N(mean, covariance) over R^d.
struct Gaussian {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;  ///< symmetric positive definite
  int dim() const { return static_cast<int>(mean.size()); }
};

/// KL(p || q) in closed form. Throws rkhs::Error if the dimensions differ or a covariance is
/// not positive definite.
double KlDivergence(const Gaussian& p, const Gaussian& q);
/// Differential entropy (1/2) log |2 pi e Sigma|.
double Entropy(const Gaussian& g);

/// The minimizer of REPS's dual and what it implies.
struct RepsDual {
  double eta = 0.0;   ///< the temperature (in the returns' units)
  double dual = 0.0;  ///< g(eta)
  /// KL(w || uniform) of the normalized sample weights w_i ∝ exp(R_i / eta): eps at an interior
  /// minimum, below eps when eps >= log N cannot be reached (eta at its lower bound).
  double weights_kl = 0.0;
  int evaluations = 0;  ///< dual evaluations by NLopt
  bool at_lower_bound = false;
  std::string status;  ///< NLopt's result code name
};

/// Minimizes g(eta) for returns R (N >= 2, finite) and KL bound eps > 0. The returns are
/// shifted by their maximum and scaled by their range for the solve (g is equivariant: eta
/// scales with the returns); all returns equal gives eta = +inf-like (uniform weights, weights
/// KL 0). Throws rkhs::Error naming the argument on bad input.
RepsDual SolveRepsDual(const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon);
/// g(eta) itself (for tests), computed with the max-shift.
double RepsDualValue(const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon, double eta);
/// The normalized weights exp((R_i - max R) / eta) / sum.
Eigen::VectorXd RepsWeights(const Eigen::Ref<const Eigen::VectorXd>& returns, double eta);

/// One REPS update of `current` from samples (d x N, columns theta_i) and their returns.
struct RepsStep {
  Gaussian next;
  RepsDual dual;
  double kl = 0.0;            ///< KL(next || current): the KL actually reached by the ML fit
  double entropy_loss = 0.0;  ///< H(current) - H(next)
  /// The refit covariance is not numerically positive definite (the weights sit on fewer than
  /// d + 1 affinely independent samples): `next` is unusable, kl and entropy_loss are NaN.
  bool collapsed = false;
};
/// The weighted ML fit: mean sum w_i theta_i, covariance sum w_i (theta_i - mean)(...)^T plus
/// `min_variance` I (>= 0, keeps the fit positive definite when few weights are non-zero).
RepsStep RepsUpdate(const Gaussian& current, const Eigen::Ref<const Eigen::MatrixXd>& samples,
                    const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon,
                    double min_variance = 0.0);

/// A quadratic model R_hat(z) = z^T A z + b^T z + c (A symmetric).
struct QuadraticModel {
  Eigen::MatrixXd a;
  Eigen::VectorXd b;
  double c = 0.0;
  double Evaluate(const Eigen::Ref<const Eigen::VectorXd>& z) const;
};
/// Ridge regression of y on [1, z, z_i z_j (i <= j)] (features of z's columns, d x N); the
/// penalty `ridge` (>= 0) is on every coefficient but the intercept's, relative to N (the
/// objective is mean squared error + ridge |w|^2). Solved in the dual (N x N) form when the
/// feature count exceeds N. Throws rkhs::Error if a solve fails.
QuadraticModel FitQuadraticModel(const Eigen::Ref<const Eigen::MatrixXd>& z,
                                 const Eigen::Ref<const Eigen::VectorXd>& y, double ridge);

/// MORE's dual minimizer in whitened coordinates (q = N(0, I)).
struct MoreDual {
  double eta = 0.0, omega = 0.0;
  double dual = 0.0;
  double kl = 0.0;       ///< KL(pi || q) at the minimizer (<= eps up to the solver tolerance)
  double entropy = 0.0;  ///< H(pi) (>= the floor up to the tolerance)
  Gaussian next;         ///< pi = N(M^{-1} b, s M^{-1}) in whitened coordinates
  int evaluations = 0;
  std::string status;
};
/// g(eta, omega) and its gradient (for tests); +inf where eta I - 2A is not positive definite.
double MoreDualValue(const QuadraticModel& model, double epsilon, double entropy_floor, double eta,
                     double omega, double* d_eta = nullptr, double* d_omega = nullptr);
/// Minimizes the dual for eps > 0 and the entropy floor h (in whitened coordinates).
MoreDual SolveMoreDual(const QuadraticModel& model, double epsilon, double entropy_floor);

/// The contextual form of MORE's dual (MOTO's per-step problem, moto.hpp): a model
/// R_hat(x, z) = z^T A z + b(x)^T z + c(x) whose linear term depends on a context x, q = N(0, I)
/// for every context, and the bounds on the KL and the entropy averaged over the contexts. The
/// solution is pi(z | x) = N(M^{-1} b(x), s M^{-1}) and the dual is MORE's with b^T M^{-1} b
/// replaced by its average tr(M^{-1} E[b b^T]) and c by E[c(x)]; dg/deta = eps - E_x KL,
/// dg/domega = H(pi) - h as before. `b_moment` = E[b b^T] (d x d, positive semi-definite),
/// `c` = E[c(x)]. The returned `next` has the covariance s M^{-1} and an empty mean.
double ContextualMoreDualValue(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b_moment, double c,
                               double epsilon, double entropy_floor, double eta, double omega,
                               double* d_eta = nullptr, double* d_omega = nullptr);
MoreDual SolveContextualMoreDual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b_moment,
                                 double c, double epsilon, double entropy_floor);

/// One MORE update of `current`: whiten the samples, fit the model, solve the dual, map back.
struct MoreStep {
  Gaussian next;
  MoreDual dual;
  double kl = 0.0;            ///< KL(next || current), = dual.kl (KL is affine invariant)
  double entropy_loss = 0.0;  ///< H(current) - H(next)
  double model_r2 = 0.0;      ///< coefficient of determination of the fit on the samples
};
/// `epsilon` the KL bound, `entropy_loss_bound` beta (H(current) - H(next) <= beta; +inf for
/// none), `ridge` the regression's penalty.
MoreStep MoreUpdate(const Gaussian& current, const Eigen::Ref<const Eigen::MatrixXd>& samples,
                    const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon,
                    double entropy_loss_bound, double ridge);

}  // namespace rkhs::search
