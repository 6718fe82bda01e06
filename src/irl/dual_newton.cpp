// Damped Newton minimization of the IRL dual.
#include "rkhs/irl/dual_newton.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"

namespace rkhs::irl {

const base::OptionSchema<DualNewtonOptions>& DualNewtonOptions::Schema() {
  using O = DualNewtonOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("gradient_tolerance", &O::gradient_tolerance, "stop at |grad G|_inf <= this",
               base::FiniteAbove(0.0))
          .Add("max_iterations", &O::max_iterations, "Newton iterations cap",
               base::InRange(1, 100000))
          .Nest("dual", &O::dual, DualOptions::Schema());
  return schema;
}

bool DualNewtonOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

std::string DualNewtonReport::BriefReport() const {
  char b[200];
  std::snprintf(b, sizeof b, "newton: %s, %d iterations, G* = %.17g, |grad|_inf = %.3g, %.3g s",
                std::string(base::EnumName(termination)).c_str(), iterations, dual, gradient_norm,
                seconds);
  std::string out = b;
  if (!message.empty()) out.append(" (").append(message).append(")");
  return out;
}

DualNewtonReport MinimizeDualNewton(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::VectorXd>& theta0,
                                    const DualNewtonOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("newton: " + why);
  if (mdp.expert_occupancy.size() == 0) throw Error("the dual needs expert_occupancy");
  const auto start = std::chrono::steady_clock::now();
  const Eigen::MatrixXd u = IdentifiableSubspace(mdp);
  DualNewtonReport r;
  DualEvaluation e = EvaluateDual(mdp, theta0, options.dual);
  r.termination = tabular::Termination::kMaxIterations;
  for (r.iterations = 0; r.iterations < options.max_iterations; ++r.iterations) {
    r.gradient_norm = e.gradient.lpNorm<Eigen::Infinity>();
    if (r.gradient_norm <= options.gradient_tolerance) {
      r.termination = tabular::Termination::kConverged;
      break;
    }
    const Eigen::VectorXd step = SubspaceSolve(DualHessian(mdp, e), u, e.gradient);
    const double slope = e.gradient.dot(step);
    if (!step.allFinite() || !(slope > 0.0)) {
      r.termination = tabular::Termination::kNumericalFailure;
      r.message = "the Newton step is not a descent direction";
      break;
    }
    double t = 1.0;
    bool accepted = false;
    for (int k = 0; k < 60; ++k, t *= 0.5) {
      DualEvaluation trial = EvaluateDual(mdp, e.theta - t * step, options.dual, &e.values.v);
      // Armijo, with a round-off allowance: near the minimum G changes below its precision.
      const double allowance = 1e-15 * (1.0 + std::abs(e.dual));
      // Near theta* the decrease of G (~|grad|^2) drops below its rounding; a step that halves
      // the gradient without raising G beyond rounding is then progress.
      const bool gradient_progress =
          trial.dual <= e.dual + 1e-14 * (1.0 + std::abs(e.dual)) &&
          trial.gradient.lpNorm<Eigen::Infinity>() <= 0.5 * r.gradient_norm;
      if (trial.dual <= e.dual - 1e-4 * t * slope + allowance || gradient_progress) {
        e = std::move(trial);
        accepted = true;
        break;
      }
    }
    if (!accepted) {
      r.termination = tabular::Termination::kNumericalFailure;
      r.message = "the line search found no decrease";
      break;
    }
  }
  r.gradient_norm = e.gradient.lpNorm<Eigen::Infinity>();
  if (r.termination == tabular::Termination::kMaxIterations &&
      r.gradient_norm <= options.gradient_tolerance)
    r.termination = tabular::Termination::kConverged;
  r.theta = e.theta;
  r.dual = e.dual;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

}  // namespace rkhs::irl
