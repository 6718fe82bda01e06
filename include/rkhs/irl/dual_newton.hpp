// rkhs/irl/dual_newton.hpp — the minimizer theta* and the minimum G* of the IRL dual by a damped
// Newton method: theta <- theta - t Hess^{-1} grad G with the exact Hessian (geometry.hpp) on the
// identifiable subspace (the constant directions are left as they are), t from Armijo
// backtracking (t = 1, 1/2, ...; sufficient decrease 1e-4 t grad . step). G is convex, so the
// iteration converges globally and quadratically near theta*. Dense (small MDPs).
#pragma once

#include <Eigen/Dense>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/irl/dual.hpp"
#include "rkhs/tabular/mdp.hpp"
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
  DualOptions dual = [] {
    DualOptions o;
    o.soft.method = tabular::SoftValueMethod::kPolicyIteration;
    o.soft.tolerance = 1e-13;
    return o;
  }();
  static const base::OptionSchema<DualNewtonOptions>& Schema();
  bool IsValid(std::string* why) const;
};

struct DualNewtonReport {
  tabular::Termination termination = tabular::Termination::kNumericalFailure;
  Eigen::VectorXd theta;     ///< theta*
  double dual = 0.0;         ///< G* = G(theta*)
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

}  // namespace rkhs::irl
