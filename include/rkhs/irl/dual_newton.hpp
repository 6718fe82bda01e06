// rkhs/irl/dual_newton.hpp — the minimizer theta* and the minimum G* of the IRL dual by a damped
// Newton method: theta <- theta - t Hess^{-1} grad G with the exact Hessian (geometry.hpp) on the
// identifiable subspace (the constant directions are left as they are), t from Armijo
// backtracking (t = 1, 1/2, ...; sufficient decrease 1e-4 t grad . step). G is convex, so the
// iteration converges globally and quadratically near theta*. Dense (small MDPs).
//
// At scale (10^5-10^6 states, d = S A) the same damped Newton iteration runs matrix-free
// (MinimizeDualNewtonCg): the step solves Hess p = grad G by preconditioned conjugate gradients
// with exact Hessian-vector products,
//   Hess v = Psi^T J Psi v + Cov_rho_hat[Psi v] / beta,   J = d rho_pi / d r,
// where J w costs two sparse solves with the factorization of the current policy
// (tabular::OccupancySolver: dV = (I - gamma P_pi)^{-1} E_pi[w], then the policy's change, then
// d rho_s = gamma (I - gamma P_pi^T)^{-1} P^T (rho_s d pi)); the preconditioner is the diagonal
// rho_pi + rho_hat / beta (for one-hot features the diagonal of both terms up to their O(rho^2)
// parts; for general features the diagonal of Psi^T diag(rho_pi + rho_hat / beta) Psi). CG
// stops at a relative residual min(0.5, sqrt(|grad|_inf)) (a superlinear inexact Newton
// method); the line search and stopping rule are the dense Newton's.
//
// Factorization-free (newton.dual.occupancy.method = anderson): the two solves of every product
// are Anderson-accelerated sweeps (tabular::SolveTransitionSystemAnderson) to the relative bound
// product_tolerance, and the evaluations' occupancies the same sweeps warm-started from the
// previous one; nothing is factorized (a factorization of a near-uniform policy's matrix at 10^5
// states costs ~20 s, a sweep ~1 ms). With newton.dual.soft.method = anderson the soft values
// need none either. The products' errors change the CG steps only, not G* or the stopping rule,
// which use the evaluations' gradients.
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/irl/dual.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"
#include "rkhs/tabular/termination.hpp"

namespace rkhs::irl {

struct DualNewtonOptions {
  /// Stop when |grad G|_inf <= gradient_tolerance. Default 1e-11: grad G is a difference of
  /// probabilities (entries <= 1); at 1e-11 the gap G - G* is ~|grad|^2 / lambda_min, far below
  /// 1e-12 for the MDPs here.
  double gradient_tolerance = 1e-11;
  /// Newton iterations cap. Default 100 (quadratic convergence needs ~10 from a fair start).
  int max_iterations = 100;
  /// The dual's evaluation; the soft values by policy iteration to 1e-13 (G to round-off).
  DualOptions dual = DualOptions::Exact(1e-13);
  static const base::OptionSchema<DualNewtonOptions>& Schema();
  bool IsValid(std::string* why) const;
};

struct DualNewtonReport {
  tabular::Termination termination = tabular::Termination::kNumericalFailure;
  Eigen::VectorXd theta;       ///< theta*
  double dual = 0.0;           ///< G* = G(theta*)
  double gradient_norm = 0.0;  ///< |grad G(theta*)|_inf
  int iterations = 0;
  double seconds = 0.0;
  std::string message;
  bool converged() const { return termination == tabular::Termination::kConverged; }
  std::string BriefReport() const;
};

/// Minimizes G from theta0 (d). Throws rkhs::Error without an expert occupancy or for invalid
/// options; numerical trouble is a termination status.
DualNewtonReport MinimizeDualNewton(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::VectorXd>& theta0,
                                    const DualNewtonOptions& options = {});

/// Hess G(theta) v at an evaluation (d), by two sparse solves with `solver`'s factorization of
/// e's policy (Factorize is called; a no-op when e's occupancy solve left it in place).
Eigen::VectorXd DualHessianProduct(const tabular::TabularMdp& mdp, const DualEvaluation& e,
                                   tabular::OccupancySolver& solver,
                                   const Eigen::Ref<const Eigen::VectorXd>& v);

/// Hess G(theta) v with both solves by Anderson-accelerated sweeps (file comment): dV to
/// |dV - dV*|_inf <= tolerance |E_pi[w]|_inf / (1 - gamma), d rho_s to |. - .*|_1 <= tolerance
/// |b|_1 / (1 - gamma) (the norms' bounds on the exact solutions), Anderson(depth), at most
/// max_sweeps sweeps each; `sweeps` (optional) adds the sweeps taken.
Eigen::VectorXd DualHessianProductIterative(const tabular::TabularMdp& mdp,
                                            const DualEvaluation& e,
                                            const Eigen::Ref<const Eigen::VectorXd>& v,
                                            double tolerance, int depth, int max_sweeps,
                                            long long* sweeps = nullptr);

struct DualNewtonCgOptions {
  /// The outer iteration's stopping rule, line search and evaluation (newton.*): as the dense
  /// Newton's (|grad G|_inf <= 1e-11, soft values by policy iteration to 1e-13).
  DualNewtonOptions newton;
  /// CG iterations cap per Newton step. Default 2000 (a step then costs at most 4000 solves).
  int max_cg_iterations = 2000;
  /// Factorization-free products (newton.dual.occupancy.method = anderson): their solves'
  /// relative bound. Default 1e-10 (CG's residual targets are >= ~1e-6 relative near theta*).
  double product_tolerance = 1e-10;
  /// Factorization-free: once |grad G|_inf <= polish_gradient the remaining iterations evaluate
  /// with factorizations (soft values by policy iteration on one OccupancySolver, the occupancy
  /// and the products by its solves). Iterative soft values stop at their round-off floor, which
  /// leaves G noisy at ~1e-12 on the 10^5-state gridworld while grad G is good to ~1e-14; the
  /// last Newton steps' decreases of G are below that. The policies are directed by then, so
  /// their factorizations are cheap. Default 1e-7; 0: never (the run may then stop at the
  /// evaluations' precision, "the line search found no decrease").
  double polish_gradient = 1e-7;
  /// Keys newton.*, max_cg_iterations, product_tolerance, polish_gradient.
  static const base::OptionSchema<DualNewtonCgOptions>& Schema();
  bool IsValid(std::string* why) const;
};

struct DualNewtonCgReport : DualNewtonReport {
  int cg_iterations = 0;            ///< total over the Newton steps
  int evaluations = 0;              ///< dual evaluations (soft values + occupancy)
  int factorizations = 0;           ///< UMFPACK numeric factorizations
  double evaluation_seconds = 0.0;  ///< of `seconds`: the dual evaluations
  long long product_sweeps = 0;     ///< factorization-free: the products' sweeps in all
  int polish_iteration = -1;        ///< the Newton iteration that switched to factorized (-1: none)
};

/// Minimizes G from theta0 (d) by the matrix-free Newton-CG method (file comment). Any size; the
/// MDP's occupancy and policy evaluations go through one tabular::OccupancySolver, or with
/// newton.dual.occupancy.method = anderson through Anderson sweeps (no factorization). Throws
/// rkhs::Error without an expert occupancy or for invalid options.
DualNewtonCgReport MinimizeDualNewtonCg(const tabular::TabularMdp& mdp,
                                        const Eigen::Ref<const Eigen::VectorXd>& theta0,
                                        const DualNewtonCgOptions& options = {});

}  // namespace rkhs::irl
