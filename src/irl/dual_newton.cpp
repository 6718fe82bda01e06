// Damped Newton minimization of the IRL dual.
#include "rkhs/irl/dual_newton.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/irl/geometry.hpp"
#include "rkhs/irl/lanczos.hpp"

namespace rkhs::irl {

const base::OptionSchema<DualNewtonOptions>& DualNewtonOptions::Schema() {
  using O = DualNewtonOptions;
  static const auto schema = base::OptionSchema<O>()
                                 .Add("gradient_tolerance", &O::gradient_tolerance,
                                      "stop at |grad G|_inf <= this", base::FiniteAbove(0.0))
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

namespace {

// Armijo backtracking along -step from e (t = 1, 1/2, ..., 60 halvings): on success e is the
// accepted evaluation. `evaluate(theta, warm)` evaluates the dual.
template <class Evaluate>
bool DampedStep(DualEvaluation& e, const Eigen::VectorXd& step, double slope, double gradient_norm,
                const Evaluate& evaluate) {
  double t = 1.0;
  for (int k = 0; k < 60; ++k, t *= 0.5) {
    DualEvaluation trial = evaluate(Eigen::VectorXd(e.theta - t * step), &e.values.v);
    // Armijo, with a round-off allowance: near the minimum G changes below its precision.
    const double allowance = 1e-15 * (1.0 + std::abs(e.dual));
    // Near theta* the decrease of G (~|grad|^2) drops below its rounding; a step that halves
    // the gradient without raising G beyond rounding is then progress.
    const bool gradient_progress = trial.dual <= e.dual + 1e-14 * (1.0 + std::abs(e.dual)) &&
                                   trial.gradient.lpNorm<Eigen::Infinity>() <= 0.5 * gradient_norm;
    if (trial.dual <= e.dual - 1e-4 * t * slope + allowance || gradient_progress) {
      e = std::move(trial);
      return true;
    }
  }
  return false;
}

// The Newton iteration of both methods: `solve(e)` returns the step p ~ Hess^{-1} grad G.
// `refine(e)` (called at the top of every iteration) may re-evaluate e more exactly.
template <class Evaluate, class Solve, class Refine>
void NewtonIterations(const Eigen::Ref<const Eigen::VectorXd>& theta0,
                      const DualNewtonOptions& options, const Evaluate& evaluate,
                      const Solve& solve, DualNewtonReport& r, const Refine& refine) {
  DualEvaluation e = evaluate(Eigen::VectorXd(theta0), nullptr);
  r.termination = tabular::Termination::kMaxIterations;
  for (r.iterations = 0; r.iterations < options.max_iterations; ++r.iterations) {
    refine(e);
    r.gradient_norm = e.gradient.lpNorm<Eigen::Infinity>();
    if (r.gradient_norm <= options.gradient_tolerance) {
      r.termination = tabular::Termination::kConverged;
      break;
    }
    const Eigen::VectorXd step = solve(e);
    const double slope = e.gradient.dot(step);
    if (!step.allFinite() || !(slope > 0.0)) {
      r.termination = tabular::Termination::kNumericalFailure;
      r.message = "the Newton step is not a descent direction";
      break;
    }
    if (!DampedStep(e, step, slope, r.gradient_norm, evaluate)) {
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
}

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

DualNewtonReport MinimizeDualNewton(const tabular::TabularMdp& mdp,
                                    const Eigen::Ref<const Eigen::VectorXd>& theta0,
                                    const DualNewtonOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("newton: " + why);
  if (mdp.expert_occupancy.size() == 0) throw Error("the dual needs expert_occupancy");
  const auto start = std::chrono::steady_clock::now();
  const Eigen::MatrixXd u = IdentifiableSubspace(mdp);
  DualNewtonReport r;
  auto evaluate = [&](const Eigen::VectorXd& theta, const Eigen::VectorXd* warm) {
    return EvaluateDual(mdp, theta, options.dual, warm);
  };
  auto solve = [&](const DualEvaluation& e) {
    return Eigen::VectorXd(SubspaceSolve(DualHessian(mdp, e), u, e.gradient));
  };
  NewtonIterations(theta0, options, evaluate, solve, r, [](DualEvaluation&) {});
  r.seconds = Since(start);
  return r;
}

namespace {

// Hess G v (the header's formula) with the two solves given: solve_evaluation(b) = (I - gamma
// P_pi)^{-1} b, solve_occupancy(b) = (I - gamma P_pi^T)^{-1} b.
template <class SolveEvaluation, class SolveOccupancy>
Eigen::VectorXd HessianProduct(const tabular::TabularMdp& mdp, const DualEvaluation& e,
                               const Eigen::Ref<const Eigen::VectorXd>& v,
                               SolveEvaluation solve_evaluation, SolveOccupancy solve_occupancy) {
  if (!e.has_dual) throw Error("the dual Hessian needs expert_occupancy");
  const int ns = mdp.num_states, na = mdp.num_actions;
  const Eigen::MatrixXd& pi = e.values.policy;
  const Eigen::MatrixXd w = RewardsOf(mdp, v);  // Psi v, S x A
  // dV = (I - gamma P_pi)^{-1} E_pi[w] (the soft values' derivative along w).
  const Eigen::VectorXd dv = solve_evaluation(Eigen::VectorXd((pi.array() * w.array()).rowwise().sum()));
  // d log pi = w + gamma P dV - dV(s); d pi = pi d log pi; c = rho_s d pi.
  const Eigen::VectorXd pdv = mdp.transitions * dv;  // S A, row s * A + a
  Eigen::MatrixXd c(ns, na);
  for (int s = 0; s < ns; ++s)
    for (int a = 0; a < na; ++a)
      c(s, a) =
          e.state_occupancy(s) * pi(s, a) * (w(s, a) + mdp.gamma * pdv(mdp.Row(s, a)) - dv(s));
  // d rho_s = gamma (I - gamma P_pi^T)^{-1} P^T c.
  const Eigen::VectorXd drho_s = solve_occupancy(
      Eigen::VectorXd(mdp.gamma * (mdp.transitions.transpose() * FlattenStateAction(c))));
  // J w = rho_s d pi + pi d rho_s; plus Cov_rho_hat[w] / beta = (rho_hat w - rho_hat (rho_hat .
  // w)).
  const Eigen::MatrixXd& rho_hat = e.target_occupancy;
  const double mean = (rho_hat.array() * w.array()).sum();
  Eigen::MatrixXd jw = c + (pi.array().colwise() * drho_s.array()).matrix();
  jw += (rho_hat.array() * (w.array() - mean)).matrix() / mdp.beta;
  return FeatureExpectation(mdp, jw);
}

}  // namespace

Eigen::VectorXd DualHessianProduct(const tabular::TabularMdp& mdp, const DualEvaluation& e,
                                   tabular::OccupancySolver& solver,
                                   const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (!e.has_dual) throw Error("the dual Hessian needs expert_occupancy");
  solver.Factorize(e.values.policy);
  return HessianProduct(
      mdp, e, v, [&](const Eigen::VectorXd& b) { return solver.SolveEvaluation(b); },
      [&](const Eigen::VectorXd& b) { return solver.SolveOccupancySystem(b); });
}

Eigen::VectorXd DualHessianProductIterative(const tabular::TabularMdp& mdp,
                                            const DualEvaluation& e,
                                            const Eigen::Ref<const Eigen::VectorXd>& v,
                                            double tolerance, int depth, int max_sweeps,
                                            long long* sweeps) {
  const double scale = 1.0 / (1.0 - mdp.gamma);
  auto solve = [&](const Eigen::VectorXd& b, bool transpose) {
    const double size = transpose ? b.lpNorm<1>() : b.lpNorm<Eigen::Infinity>();
    if (size == 0.0) return Eigen::VectorXd(Eigen::VectorXd::Zero(b.size()));
    tabular::TransitionSolveOptions o;
    o.tolerance = tolerance * scale * size;
    o.depth = depth;
    o.max_iterations = max_sweeps;
    o.tolerance_name = "product_tolerance";
    o.max_iterations_name = "occupancy.max_iterations";
    int n = 0;
    Eigen::VectorXd x = tabular::SolveTransitionSystemAnderson(mdp, e.values.policy, b, transpose,
                                                               o, nullptr, &n,
                                                               "dual Hessian product");
    if (sweeps != nullptr) *sweeps += n;
    return x;
  };
  return HessianProduct(
      mdp, e, v, [&](const Eigen::VectorXd& b) { return solve(b, false); },
      [&](const Eigen::VectorXd& b) { return solve(b, true); });
}

const base::OptionSchema<DualNewtonCgOptions>& DualNewtonCgOptions::Schema() {
  using O = DualNewtonCgOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest("newton", &O::newton, DualNewtonOptions::Schema())
          .Add("max_cg_iterations", &O::max_cg_iterations, "CG iterations cap per Newton step",
               base::InRange(1, 10000000))
          .Add("product_tolerance", &O::product_tolerance,
               "factorization-free products (occupancy.method anderson): the solves' relative "
               "bound",
               base::InRange(1e-15, 1e-2))
          .Add("polish_gradient", &O::polish_gradient,
               "factorization-free: |grad G|_inf below which the iteration switches to "
               "factorized evaluations (0: never)",
               base::InRange(0.0, 1.0));
  return schema;
}

bool DualNewtonCgOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

DualNewtonCgReport MinimizeDualNewtonCg(const tabular::TabularMdp& mdp,
                                        const Eigen::Ref<const Eigen::VectorXd>& theta0,
                                        const DualNewtonCgOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("newton-cg: " + why);
  if (mdp.expert_occupancy.size() == 0) throw Error("the dual needs expert_occupancy");
  const auto start = std::chrono::steady_clock::now();
  const tabular::OccupancyOptions& occupancy = options.newton.dual.occupancy;
  bool iterative = occupancy.method == tabular::OccupancyMethod::kAnderson;
  // The factorizing solver (its symbolic analysis) only when it is used.
  std::unique_ptr<tabular::OccupancySolver> solver;
  if (!iterative) solver = std::make_unique<tabular::OccupancySolver>(mdp);
  DualNewtonCgReport r;
  Eigen::VectorXd last_occupancy;  // iterative: the warm start of the next evaluation's
  // Factorization-free until |grad G|_inf <= polish_gradient, then factorized: soft values by
  // policy iteration on one OccupancySolver (the policies are then directed, their
  // factorizations cheap) and G to round-off, which the last steps' decreases need.
  bool polishing = false;
  irl::DualOptions polish = options.newton.dual;
  polish.soft.method = tabular::SoftValueMethod::kPolicyIteration;
  auto evaluate = [&](const Eigen::VectorXd& theta, const Eigen::VectorXd* warm) {
    const auto t0 = std::chrono::steady_clock::now();
    DualEvaluation e =
        EvaluateDual(mdp, theta, polishing ? polish : options.newton.dual, warm, solver.get(),
                     last_occupancy.size() > 0 ? &last_occupancy : nullptr);
    if (iterative) last_occupancy = e.state_occupancy;
    ++r.evaluations;
    r.evaluation_seconds += Since(t0);
    return e;
  };
  auto refine = [&](DualEvaluation& e) {
    if (!iterative || polishing || options.polish_gradient <= 0.0 ||
        e.gradient.lpNorm<Eigen::Infinity>() > options.polish_gradient)
      return;
    polishing = true;
    iterative = false;
    solver = std::make_unique<tabular::OccupancySolver>(mdp);
    e = evaluate(e.theta, &e.values.v);
    r.polish_iteration = r.iterations;
  };
  auto product = [&](const DualEvaluation& e, const Eigen::VectorXd& v) {
    return iterative ? DualHessianProductIterative(mdp, e, v, options.product_tolerance,
                                                   occupancy.anderson_depth,
                                                   occupancy.max_iterations, &r.product_sweeps)
                     : DualHessianProduct(mdp, e, *solver, v);
  };
  auto solve = [&](const DualEvaluation& e) {
    // Jacobi-like preconditioner: the diagonal of Psi^T diag(rho_pi + rho_hat / beta) Psi.
    const Eigen::MatrixXd weight = e.occupancy + e.target_occupancy / mdp.beta;
    Eigen::VectorXd diag = FeatureDiagonal(mdp, weight);
    // Pairs no occupancy reaches carry no curvature (null directions): a floor keeps D^{-1} finite.
    const double floor = 1e-12 * std::max(diag.maxCoeff(), 1e-300);
    diag = diag.cwiseMax(floor);
    const Eigen::VectorXd& g = e.gradient;
    const double eta = std::min(0.5, std::sqrt(g.lpNorm<Eigen::Infinity>()));
    // Round-off at the null directions can end CG by a non-positive curvature: p is kept.
    const PcgResult cg = PreconditionedConjugateGradient(
        [&](const Eigen::VectorXd& dir) { return product(e, dir); }, diag, g, eta * g.norm(),
        options.max_cg_iterations, Eigen::MatrixXd(g.size(), 0));
    r.cg_iterations += cg.products;
    Eigen::VectorXd p = cg.x;
    // No CG progress at all: the preconditioned gradient (a descent direction).
    if (p.isZero(0.0)) p = g.cwiseQuotient(diag);
    return p;
  };
  NewtonIterations(theta0, options.newton, evaluate, solve, r, refine);
  r.factorizations = solver ? solver->factorizations() : 0;
  r.seconds = Since(start);
  return r;
}

}  // namespace rkhs::irl
