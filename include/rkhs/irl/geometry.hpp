// rkhs/irl/geometry.hpp — the information geometry of the IRL dual (seed 000: Lemma 3.8,
// Proposition 3.4, Propositions 3.11 / 3.12, Corollary C.3).
//
//   Fisher         F(rho) = Cov_rho[psi]  (the FIM of the exponential family rho ∝ exp(phi . psi))
//   integral FIM   H = int_0^1 F(rho_tau) dtau along the e-geodesic from the target rho_hat
//                  (tau = 0) to the agent's occupancy rho_pi (tau = 1):
//                  rho_tau ∝ rho_hat^{1 - tau} rho_pi^tau   (= rho_{phi_hat + tau (phi_rho - phi_hat)})
//                  Lemma 3.8: grad G = H (phi_rho - phi_hat), so the functional direction
//                  delta = theta - beta log(rho_E / rho_pi) = beta H^{-1} grad G (one-hot).
//   Hessian        grad^2 G(theta) = Psi^T (d rho_pi / d r) Psi + (1 / beta) Cov_rho_hat[psi]
//                  (exact: d rho_pi / d r from the soft Bellman and flow equations)
//   integral Hessian  Hbar = int_0^1 grad^2 G(theta* + tau (theta - theta*)) dtau
//                  Proposition 3.4: theta* = theta - Hbar^{-1} grad G(theta).
// Integrals by Gauss-Legendre quadrature of a chosen order (exact for polynomials of degree
// 2 order - 1; the integrands are analytic in tau, so the error falls geometrically).
// Inverses and condition numbers live on the identifiable subspace U (features.hpp): for
// one-hot features every matrix here annihilates the constant direction.
// Dense d x d matrices: for small MDPs (S A <= kMaxDensePairs; the Hessian costs O((S A)^2 S)).
//
// At scale (GeometryOptions::method = lanczos; any S A) nothing d x d is formed. The extreme
// eigenvalues come from Lanczos (lanczos.hpp) on products:
//   Hbar v = sum_q w_q Hess G(theta_q) v,  theta_q = theta* + tau_q (theta - theta*): one dual
//            evaluation per Gauss-Legendre node, kept; each Hess G(theta_q) v is the Newton-CG
//            product (dual_newton.hpp: two sparse solves with that node's factorization, or
//            factorization-free Anderson sweeps to product_tolerance);
//   H v    = sum_q w_q Psi^T (diag(rho_q) - rho_q rho_q^T) Psi v, rho_q the e-geodesic's
//            occupancies at the nodes (O(q S A) per product).
// kappa_hbar and alpha_star from the extreme eigenvalues of Hbar on U; kappa_preconditioned and
// epsilon_star from the extreme generalized eigenvalues of Hbar x = lambda H x (Lanczos on H^{-1}
// Hbar in the H-inner product), the H^{-1} solves by conjugate gradients on U. For one-hot
// features H is a diagonal D = sum_q w_q diag(rho_q) minus a rank-q matrix, so with D^{-1} as the
// preconditioner D^{-1} H is the identity plus rank q and CG ends in about q + 1 iterations; for
// general features H's diagonal is only a Jacobi preconditioner.
// changing_norm_factor from lambda_max of H_{i+1} x = lambda H_i x by the same generalized
// Lanczos. U is given by its null directions (features.hpp NullDirections; for one-hot features
// the constant vector), projected out of every vector.
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/irl/dual.hpp"
#include "rkhs/irl/lanczos.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::irl {

/// Gauss-Legendre nodes and weights on [0, 1] (weights sum to 1).
struct Quadrature {
  Eigen::VectorXd nodes;
  Eigen::VectorXd weights;
};
/// order in [1, 200]; throws rkhs::Error otherwise.
Quadrature GaussLegendre(int order);

/// F(rho) = Cov_rho[psi] = Psi^T (diag(rho) - rho rho^T) Psi, d x d, for an S x A distribution.
Eigen::MatrixXd FisherInformation(const tabular::TabularMdp& mdp,
                                  const Eigen::Ref<const Eigen::MatrixXd>& rho);

/// H = int_0^1 F(rho_tau) dtau, rho_tau ∝ from^{1-tau} to^tau (both S x A, positive where
/// either is; throws rkhs::Error naming the state and action where one is 0 and the other not).
Eigen::MatrixXd IntegralFim(const tabular::TabularMdp& mdp,
                            const Eigen::Ref<const Eigen::MatrixXd>& from,
                            const Eigen::Ref<const Eigen::MatrixXd>& to, int order);

/// d rho_pi(s, a) / d r(s', a') at an evaluation (S A x S A, symmetric: the Hessian of
/// (1 - gamma) E_mu0[V] in r). Dense; throws rkhs::Error when S A > kMaxDensePairs.
Eigen::MatrixXd OccupancyJacobian(const tabular::TabularMdp& mdp, const DualEvaluation& e);

/// F(theta) = E_rho[grad_theta log rho_theta grad_theta log rho_theta^T] = (J Psi)^T
/// diag(1 / rho) (J Psi), d x d: the Fisher information of the occupancy rho_theta of the
/// soft-optimal policy of theta . psi in the reward parameters theta (seed 000's natural-gradient
/// metric M = F(theta)), J = OccupancyJacobian (pairs with rho = 0 carry no information and are
/// skipped). Not Cov_rho[psi] (FisherInformation, the Fisher in the occupancy's natural
/// parameter): F(theta) = J_phi^T Cov_rho[psi] J_phi with J_phi = d phi / d theta when rho is an
/// exponential family in psi. It annihilates every potential-shaping direction of r (the
/// policy, hence rho, does not change), not only the constant shifts.
Eigen::MatrixXd RewardFisherInformation(const tabular::TabularMdp& mdp, const DualEvaluation& e);

/// A^+ g for a symmetric positive semi-definite A: eigenvalues below 1e-9 lambda_max(A) are
/// treated as 0 (the pseudo-inverse of A's numerical range).
Eigen::VectorXd PseudoInverseSolve(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                   const Eigen::Ref<const Eigen::VectorXd>& g);

/// grad^2 G at an evaluation with an expert occupancy (d x d).
Eigen::MatrixXd DualHessian(const tabular::TabularMdp& mdp, const DualEvaluation& e);

/// Hbar = int_0^1 grad^2 G(from + tau (to - from)) dtau (from = theta*, to = theta).
Eigen::MatrixXd IntegralHessian(const tabular::TabularMdp& mdp,
                                const Eigen::Ref<const Eigen::VectorXd>& from,
                                const Eigen::Ref<const Eigen::VectorXd>& to, int order,
                                const DualOptions& options = {});

/// U (U^T A U)^{-1} U^T g: A^{-1} g on the subspace spanned by the orthonormal columns of U.
Eigen::VectorXd SubspaceSolve(const Eigen::Ref<const Eigen::MatrixXd>& a,
                              const Eigen::Ref<const Eigen::MatrixXd>& u,
                              const Eigen::Ref<const Eigen::VectorXd>& g);
/// The eigenvalues (ascending) of U^T A U, A symmetric.
Eigen::VectorXd SubspaceEigenvalues(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                    const Eigen::Ref<const Eigen::MatrixXd>& u);
/// The eigenvalues (ascending) of B^{-1} A on the subspace: U^T A U x = lambda U^T B U x, A
/// symmetric, B symmetric positive definite on U.
Eigen::VectorXd GeneralizedSubspaceEigenvalues(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                               const Eigen::Ref<const Eigen::MatrixXd>& b,
                                               const Eigen::Ref<const Eigen::MatrixXd>& u);

/// How AnalyzeGeometry finds the eigenvalues.
enum class GeometryMethod {
  kDense,    ///< d x d matrices and dense eigensolvers (S A <= kMaxDensePairs)
  kLanczos,  ///< Lanczos on Hessian- and FIM-vector products (file comment; any size)
};
constexpr auto EnumNamesOf(GeometryMethod) {
  return base::EnumTable<GeometryMethod, 2>{
      "geometry method",
      {{{GeometryMethod::kDense, "dense"}, {GeometryMethod::kLanczos, "lanczos"}}}};
}

struct GeometryOptions {
  /// Gauss-Legendre order of H and Hbar. Default 32: the integrands are analytic in tau, and
  /// 32 nodes resolve them to round-off on the two-state MDP (order 8 already to ~1e-12).
  int quadrature_order = 32;
  /// Default dense.
  GeometryMethod method = GeometryMethod::kDense;
  /// lanczos: the three eigenproblems' steps cap, tolerance and start (keys lanczos.*).
  LanczosOptions lanczos;
  /// lanczos with dual.occupancy.method = anderson (factorization-free, as DualNewtonCgOptions):
  /// the Hessian products' solves' relative bound. Default 1e-10. Otherwise each quadrature node
  /// keeps a tabular::OccupancySolver factorization of its policy for its products.
  double product_tolerance = 1e-10;
  /// lanczos: the H^{-1} solves' conjugate gradients stop at |residual| <= cg_tolerance |rhs|.
  /// Default 1e-12 (the generalized Lanczos reads B-orthogonality through them).
  double cg_tolerance = 1e-12;
  /// lanczos: their iterations cap (for one-hot features they take ~quadrature_order + 1).
  /// Default 1000.
  int max_cg_iterations = 1000;
  DualOptions dual;  ///< keys dual.*
  static const base::OptionSchema<GeometryOptions>& Schema();
  bool IsValid(std::string* why) const;
};

/// The write-up's condition numbers and contraction factors at theta (iteration i).
struct GeometryReport {
  double dual = 0.0;                ///< G(theta)
  double kappa_hbar = 0.0;          ///< kappa(Hbar) on U
  double kappa_preconditioned = 0.0;  ///< kappa(H^{-1} Hbar) on U
  double contraction_hbar = 0.0;    ///< (kappa_hbar - 1) / (kappa_hbar + 1), Prop. 3.12
  double contraction_preconditioned = 0.0;  ///< (kappa - 1) / (kappa + 1), Prop. 3.11
  double alpha_star = 0.0;    ///< 2 / (lambda_min + lambda_max) of Hbar: GD's best step
  double epsilon_star = 0.0;  ///< 2 / (beta (lambda_min + lambda_max)) of H^{-1} Hbar
  /// Corollary C.3: sqrt(lambda_max(H_i^{-1} H_{i+1})) with theta_{i+1} the functional update
  /// at epsilon_star.
  double changing_norm_factor = 0.0;
  /// changing_norm_factor * contraction_preconditioned: the functional update's contraction in
  /// the new iteration's norm.
  double functional_contraction = 0.0;
  Eigen::VectorXd hbar_eigenvalues;            ///< ascending, on U
  Eigen::VectorXd preconditioned_eigenvalues;  ///< ascending, on U
  Eigen::VectorXd next_theta;                  ///< theta_{i+1} = theta - epsilon_star delta
  /// The gradient-descent iterate at its best step, theta - alpha_star grad G (to follow GD's
  /// own trajectory in a kappa table).
  Eigen::VectorXd next_theta_vanilla;
  int subspace_dimension = 0;                  ///< dim U
  GeometryMethod method = GeometryMethod::kDense;
  /// lanczos only: the three eigenproblems (Hbar; Hbar x = lambda H x; H_{i+1} x = lambda H_i x).
  /// hbar_eigenvalues and preconditioned_eigenvalues are then not the whole spectra but the Ritz
  /// values converged to lanczos.tolerance, always with the two extremes (LanczosReport::
  /// ConvergedValues).
  LanczosReport hbar_lanczos, preconditioned_lanczos, change_lanczos;
  long long hessian_products = 0;  ///< lanczos: Hess G(theta_q) v products (all nodes)
  long long product_sweeps = 0;    ///< lanczos, factorization-free: their Anderson sweeps
  long long cg_iterations = 0;     ///< lanczos: the H^{-1} solves' products
  double seconds = 0.0;            ///< AnalyzeGeometry's wall time
  /// lanczos: all three eigenproblems converged (the dense path: true).
  bool converged() const;
};

/// The geometry at theta given the dual's minimizer theta_star, by options.method. Needs an
/// expert occupancy that is positive wherever the agent's is (throws rkhs::Error otherwise).
/// Invalid options throw rkhs::Error naming the field ("geometry: lanczos.max_steps = 0: ...").
/// A Lanczos run that does not converge is reported (LanczosReport::termination), not thrown.
GeometryReport AnalyzeGeometry(const tabular::TabularMdp& mdp,
                               const Eigen::Ref<const Eigen::VectorXd>& theta,
                               const Eigen::Ref<const Eigen::VectorXd>& theta_star,
                               const GeometryOptions& options = {});

/// The functional update's direction delta = theta - beta Proj_psi log(rho_E / rho_pi) at an
/// evaluation (Proj_psi: ProjectOntoFeatures; the identity for one-hot features). Throws
/// rkhs::Error naming the state and action where rho_E or rho_pi is 0.
Eigen::VectorXd FunctionalDirection(const tabular::TabularMdp& mdp, const DualEvaluation& e);

}  // namespace rkhs::irl
