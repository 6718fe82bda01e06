// gmres and bicgstab: restarted GMRES and BiCGSTAB on a LinearOperator (docs/design.md §3).
#include "solvers/krylov.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "dense_system.hpp"
#include "rkhs/base/error.hpp"
#include "solvers/nystrom_preconditioner.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval::internal {
namespace {

// The outcome of a Krylov run that ended with relative residual `rel`: converged if rel meets
// the tolerance, else `stop` (why_stopped says how it ended). Shared by GMRES and BiCGSTAB.
void Finish(double rel, Termination stop, const std::string& why_stopped, double tolerance,
            IterativeOutcome& out) {
  out.relative_residual = rel;
  out.converged = rel <= tolerance;
  out.termination = out.converged ? Termination::kConverged : stop;
  out.message = out.converged
                    ? "converged: relative residual " + Sci(rel) + " <= tolerance " + Sci(tolerance)
                    : "not converged (" + why_stopped + "): relative residual " + Sci(rel) +
                          ", tolerance " + Sci(tolerance);
}

// ||b - A x|| / bnorm into r (the residual vector); one product.
double TrueResidual(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                    const Eigen::VectorXd& x, double bnorm, Eigen::VectorXd& r, int& matvecs) {
  A.Apply(x, r);
  ++matvecs;
  r = b - r;
  return r.norm() / bnorm;
}

// A P^-1 for right preconditioning: one product with A and one application of P^-1 each; counts
// the applications.
class RightPreconditioned final : public LinearOperator {
 public:
  RightPreconditioned(const LinearOperator& A, const LinearOperator& inverse)
      : A_(A), inverse_(inverse), tmp_(A.size()) {}
  Eigen::Index size() const override { return A_.size(); }
  void Apply(const Eigen::Ref<const Eigen::VectorXd>& x,
             Eigen::Ref<Eigen::VectorXd> y) const override {
    inverse_.Apply(x, tmp_);
    ++applies_;
    A_.Apply(tmp_, y);
  }
  double KernelEvaluationsPerApply() const override { return A_.KernelEvaluationsPerApply(); }
  // beta = P^-1 u in place.
  void Recover(Eigen::VectorXd& u) const {
    inverse_.Apply(u, tmp_);
    ++applies_;
    u = tmp_;
  }
  int applies() const { return applies_; }
  double EvaluationsOfApplies() const { return inverse_.KernelEvaluationsPerApply() * applies_; }

 private:
  const LinearOperator& A_;
  const LinearOperator& inverse_;
  mutable Eigen::VectorXd tmp_;
  mutable int applies_ = 0;
};

// The Krylov method of o.solver on `A` (preconditioned on the right by `inverse` when given:
// on A P^-1, then x = P^-1 u). The outcome's products are products with A.
IterativeOutcome RunKrylov(const LinearOperator& A, const LinearOperator* inverse,
                           const Eigen::Ref<const Eigen::VectorXd>& b, const IterativeOptions& it,
                           SolverType solver, Eigen::VectorXd& x, Eigen::MatrixXd& basis,
                           int* applies, double* apply_evaluations) {
  if (!inverse) {
    return solver == SolverType::kGmres ? Gmres(A, b, it, x, basis) : Bicgstab(A, b, it, x);
  }
  const RightPreconditioned AP(A, *inverse);
  const IterativeOutcome out =
      solver == SolverType::kGmres ? Gmres(AP, b, it, x, basis) : Bicgstab(AP, b, it, x);
  AP.Recover(x);
  *applies += AP.applies();
  *apply_evaluations += AP.EvaluationsOfApplies();
  return out;
}

}  // namespace

IterativeOutcome Gmres(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                       const IterativeOptions& options, Eigen::VectorXd& x,
                       Eigen::MatrixXd& basis) {
  IterativeOutcome out;
  if (HandleZeroRightHandSide(b, x, out)) return out;
  const Eigen::Index n = b.size();
  const int m =
      static_cast<int>(std::max<Eigen::Index>(1, std::min<Eigen::Index>(options.restart, n)));
  if (basis.rows() != n || basis.cols() != m + 1) basis.resize(n, m + 1);
  Eigen::MatrixXd H(m + 1, m);
  Eigen::VectorXd cs(m), sn(m), g(m + 1), w(n), r(n);
  const double bnorm = b.norm();
  x.setZero(n);
  r = b;
  double rel = 1.0;
  int stalls = 0;
  std::string why_stopped;
  Termination stop = Termination::kNumericalFailure;  // why the loop ended, unless converged
  while (true) {
    if (!std::isfinite(rel)) {
      why_stopped = "non-finite residual";
      break;
    }
    if (rel <= options.tolerance) break;
    if (out.matvecs >= options.max_matvecs) {
      why_stopped = "reached the cap of " + std::to_string(options.max_matvecs) + " products";
      stop = Termination::kMaxIterations;
      break;
    }
    // One cycle of m Arnoldi steps from the current residual.
    const double beta = r.norm();
    basis.col(0) = r / beta;
    H.setZero();
    g.setZero();
    g[0] = beta;
    int j = 0;
    while (j < m && out.matvecs < options.max_matvecs - 1) {
      A.Apply(basis.col(j), w);
      ++out.matvecs;
      ++out.iterations;
      const double w_norm0 = w.norm();
      for (int pass = 0; pass < 2; ++pass) {
        for (int i = 0; i <= j; ++i) {
          const double h = basis.col(i).dot(w);
          H(i, j) += h;
          w -= h * basis.col(i);
        }
      }
      const double h_next = w.norm();
      H(j + 1, j) = h_next;
      for (int i = 0; i < j; ++i) {
        const double t = cs[i] * H(i, j) + sn[i] * H(i + 1, j);
        H(i + 1, j) = -sn[i] * H(i, j) + cs[i] * H(i + 1, j);
        H(i, j) = t;
      }
      const double denom = std::hypot(H(j, j), H(j + 1, j));
      cs[j] = denom > 0.0 ? H(j, j) / denom : 1.0;
      sn[j] = denom > 0.0 ? H(j + 1, j) / denom : 0.0;
      H(j, j) = denom;
      H(j + 1, j) = 0.0;
      g[j + 1] = -sn[j] * g[j];
      g[j] = cs[j] * g[j];
      ++j;
      // Lucky breakdown: the Krylov space is invariant, the solution lies in it.
      if (!(h_next > 1e-14 * w_norm0)) break;
      basis.col(j) = w / h_next;
      if (std::abs(g[j]) <= options.tolerance * bnorm) break;
    }
    if (j == 0) {
      why_stopped = "reached the cap of " + std::to_string(options.max_matvecs) + " products";
      stop = Termination::kMaxIterations;
      break;
    }
    // Singular Hessenberg diagonal: the least-squares problem has no unique solution.
    const auto R = H.topLeftCorner(j, j);
    if (options.estimate_condition) {
      // R = Q^T H (Givens rotations): the singular values of the Hessenberg matrix.
      const Eigen::VectorXd sigma =
          Eigen::JacobiSVD<Eigen::MatrixXd>(Eigen::MatrixXd(R)).singularValues();
      const double ratio =
          sigma[j - 1] > 0.0 ? sigma[0] / sigma[j - 1] : std::numeric_limits<double>::infinity();
      out.condition_lower_bound = std::max(out.condition_lower_bound, ratio);
    }
    if ((R.diagonal().array().abs() == 0.0).any()) {
      why_stopped = "breakdown: singular Hessenberg matrix (A is singular on the Krylov space)";
      break;
    }
    const Eigen::VectorXd y = R.triangularView<Eigen::Upper>().solve(g.head(j));
    x.noalias() += basis.leftCols(j) * y;
    const double new_rel = TrueResidual(A, b, x, bnorm, r, out.matvecs);
    if (!(new_rel < 0.99 * rel)) {
      if (++stalls >= 3) {
        rel = new_rel;
        why_stopped = "stagnated: three restart cycles without a 1% residual decrease";
        break;
      }
    } else {
      stalls = 0;
    }
    rel = new_rel;
    if (options.stop_above_condition > 0.0 &&
        out.condition_lower_bound > options.stop_above_condition) {
      why_stopped = "condition lower bound " + Sci(out.condition_lower_bound) + " above " +
                    Sci(options.stop_above_condition);
      break;
    }
  }
  if (!x.allFinite()) {
    x.setZero(n);
    rel = 1.0;
    why_stopped = "non-finite iterate (reset to 0)";
    stop = Termination::kNumericalFailure;
  }
  Finish(rel, stop, why_stopped, options.tolerance, out);
  return out;
}

IterativeOutcome Bicgstab(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                          const IterativeOptions& options, Eigen::VectorXd& x) {
  IterativeOutcome out;
  if (HandleZeroRightHandSide(b, x, out)) return out;
  const Eigen::Index n = b.size();
  const double bnorm = b.norm();
  x.setZero(n);
  Eigen::VectorXd r = b, rhat = b, p = Eigen::VectorXd::Zero(n), v = Eigen::VectorXd::Zero(n);
  Eigen::VectorXd s(n), t(n), best = x;
  double rho_old = 1.0, alpha = 1.0, omega = 1.0;
  double rel = 1.0, best_rel = 1.0, last_true = 1.0;
  bool fresh = true;  // p and v are reset (start or restart)
  int restarts = 0;
  std::string why_stopped;
  Termination stop = Termination::kNumericalFailure;  // why the loop ended, unless converged
  auto restart = [&] {
    rhat = r;
    p.setZero();
    v.setZero();
    rho_old = alpha = omega = 1.0;
    fresh = true;
    ++restarts;
  };
  while (true) {
    if (!std::isfinite(rel)) {
      why_stopped = "non-finite residual";
      break;
    }
    if (rel <= options.tolerance) {
      // Verify with the true residual; replace the recurrence residual if they disagree.
      const double true_rel = TrueResidual(A, b, x, bnorm, r, out.matvecs);
      if (true_rel <= options.tolerance) {
        rel = true_rel;
        break;
      }
      if (!(true_rel < 0.5 * last_true)) {
        rel = true_rel;
        why_stopped = "stagnated: the true residual no longer decreases after replacement";
        break;
      }
      last_true = true_rel;
      rel = true_rel;
      restart();
      continue;
    }
    if (out.matvecs + 3 > options.max_matvecs) {  // one step, and the final residual check
      why_stopped = "reached the cap of " + std::to_string(options.max_matvecs) + " products";
      stop = Termination::kMaxIterations;
      break;
    }
    if (restarts > 50) {
      why_stopped = "more than 50 breakdown restarts";
      break;
    }
    const double rho = rhat.dot(r);
    if (!(std::abs(rho) > 1e-300) ||
        std::abs(rho) < 1e-15 * rhat.norm() * r.norm()) {  // r is orthogonal to the shadow
      restart();
      continue;
    }
    if (fresh) {
      p = r;
      fresh = false;
    } else {
      const double beta = (rho / rho_old) * (alpha / omega);
      p = r + beta * (p - omega * v);
    }
    A.Apply(p, v);
    ++out.matvecs;
    const double rhat_v = rhat.dot(v);
    if (!(std::abs(rhat_v) > 0.0)) {
      restart();
      continue;
    }
    alpha = rho / rhat_v;
    s = r - alpha * v;
    ++out.iterations;
    const double s_rel = s.norm() / bnorm;
    if (s_rel <= options.tolerance) {
      x += alpha * p;
      r = s;
      rel = s_rel;
      continue;
    }
    A.Apply(s, t);
    ++out.matvecs;
    ++out.iterations;
    const double tt = t.squaredNorm();
    omega = tt > 0.0 ? t.dot(s) / tt : 0.0;
    x += alpha * p + omega * s;
    r = s - omega * t;
    rho_old = rho;
    rel = r.norm() / bnorm;
    if (rel < best_rel && std::isfinite(rel)) {
      best_rel = rel;
      best = x;
    }
    if (omega == 0.0) restart();
  }
  if (rel > options.tolerance || !x.allFinite()) {
    // Not converged: hand back the best iterate seen, with its true residual.
    x = x.allFinite() && rel <= best_rel ? x : best;
    rel = TrueResidual(A, b, x, bnorm, r, out.matvecs);
    if (!std::isfinite(rel)) {
      x.setZero(n);
      rel = 1.0;
      stop = Termination::kNumericalFailure;
    }
  }
  Finish(rel, stop, why_stopped, options.tolerance, out);
  return out;
}

IterativeOutcome SolveKrylov(const LinearOperator& A, const Eigen::VectorXd& rewards,
                             const FixedPointKrr::Options& o, Eigen::MatrixXd& basis,
                             Eigen::VectorXd& beta, SolveReport& rep, bool estimate_condition,
                             const LinearOperator* preconditioner) {
  IterativeOptions it;
  it.tolerance = o.tolerance;
  it.restart = o.gmres_restart;
  it.max_matvecs = o.max_iterations > 0 ? o.max_iterations : 1000;
  it.estimate_condition = estimate_condition;
  if (estimate_condition) it.stop_above_condition = o.max_condition;
  RKHS_CHECK(o.solver == SolverType::kGmres || o.solver == SolverType::kBicgstab,
             "SolveKrylov needs solver = gmres or bicgstab");
  double apply_evaluations = 0.0;
  const IterativeOutcome out = RunKrylov(A, preconditioner, rewards, it, o.solver, beta, basis,
                                         &rep.preconditioner_applies, &apply_evaluations);
  rep.iterations = out.matvecs;
  rep.kernel_evaluations += A.KernelEvaluationsPerApply() * out.matvecs + apply_evaluations;
  rep.relative_residual = out.relative_residual;
  rep.SetTermination(out.termination);
  rep.message = out.message + (o.matrix_free ? " (matrix-free)" : "");
  return out;
}

void SolveKrylovMixed(const LinearOperator& single, const LinearOperator& exact,
                      const Eigen::VectorXd& rewards, const FixedPointKrr::Options& o,
                      Eigen::MatrixXd& basis, Eigen::VectorXd& beta, SolveReport& rep,
                      const LinearOperator* preconditioner) {
  RKHS_CHECK(o.solver == SolverType::kGmres || o.solver == SolverType::kBicgstab,
             "SolveKrylovMixed needs solver = gmres or bicgstab");
  constexpr int kMaxRefinements = 10;
  // Inner solves aim at what the double residual needs and stop at 1e-7 (GMRES) or 1e-6
  // (BiCGSTAB, whose recurrences on float products stagnate below ~1e-6: measured 3e-7 with a
  // 1e-7 target) at the finest. (Aiming lower than needed, 0.3 x, to spare the second
  // refinement cost more GMRES products than that refinement: 71 against 56 at n = 8000.)
  const double inner_floor = o.solver == SolverType::kGmres ? 1e-7 : 1e-6;
  const Eigen::Index n = rewards.size();
  const int cap = o.max_iterations > 0 ? o.max_iterations : 1000;
  const double bnorm = rewards.norm();
  double apply_evaluations = 0.0;
  beta.setZero(n);
  Eigen::VectorXd r = rewards, d, ax(n);
  int single_products = 0, exact_products = 0, refinements = 0;
  double rel = 1.0;
  Termination stop = Termination::kMaxIterations;
  std::string why;
  if (bnorm == 0.0) {
    rel = 0.0;
    stop = Termination::kConverged;
  }
  while (stop != Termination::kConverged && bnorm > 0.0) {
    if (refinements == kMaxRefinements) {
      why = "10 refinements without reaching the tolerance";
      stop = Termination::kNumericalFailure;
      break;
    }
    const int left = cap - single_products - exact_products - 1;  // one exact check after
    if (left < 2) {
      why = "reached the cap of " + std::to_string(cap) + " products";
      stop = Termination::kMaxIterations;
      break;
    }
    IterativeOptions it;
    it.tolerance = std::clamp(o.tolerance * bnorm / r.norm(), inner_floor, 0.5);
    it.restart = o.gmres_restart;
    it.max_matvecs = left;
    const IterativeOutcome inner =
        RunKrylov(single, preconditioner, r, it, o.solver, d, basis, &rep.preconditioner_applies,
                  &apply_evaluations);
    single_products += inner.matvecs;
    ++refinements;
    // An inner solve that stagnated still made progress if its residual fell: refinement
    // continues from it (the double residual below decides).
    if (!d.allFinite() ||
        (inner.termination == Termination::kNumericalFailure && !(inner.relative_residual < 0.5))) {
      why = "the single-precision solve failed: " + inner.message;
      stop = Termination::kNumericalFailure;
      break;
    }
    beta += d;
    exact.Apply(beta, ax);
    ++exact_products;
    r = rewards - ax;
    const double previous = rel;
    rel = r.norm() / bnorm;
    if (!std::isfinite(rel)) {
      why = "non-finite residual";
      stop = Termination::kNumericalFailure;
      break;
    }
    if (rel <= o.tolerance) {
      stop = Termination::kConverged;
      break;
    }
    if (inner.termination == Termination::kMaxIterations) {
      why = "reached the cap of " + std::to_string(cap) + " products";
      stop = Termination::kMaxIterations;
      break;
    }
    if (refinements > 1 && rel > 0.5 * previous) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "refinement stagnated at a double-precision residual of %.3g: the "
                    "single-precision operator's error limits it; use matrix_free_precision = "
                    "double for this tolerance",
                    rel);
      why = buf;
      stop = Termination::kNumericalFailure;
      break;
    }
  }
  // The residual of the returned beta with the single-precision operator, for the report.
  single.Apply(beta, ax);
  ++single_products;
  rep.single_precision_residual = bnorm > 0.0 ? (rewards - ax).norm() / bnorm : 0.0;
  rep.iterations = single_products + exact_products;
  rep.kernel_evaluations +=
      exact.KernelEvaluationsPerApply() * (single_products + exact_products) + apply_evaluations;
  rep.relative_residual = rel;
  rep.SetTermination(stop);
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "%s (matrix-free, single precision): %d single-precision products in %d "
                "refinements, %d double-precision residual products; residual %.3g with the "
                "double operator, %.3g with the single one",
                stop == Termination::kConverged ? "converged" : "not converged", single_products,
                refinements, exact_products, rel, rep.single_precision_residual);
  rep.message = buf;
  if (!why.empty()) rep.message += ": " + why;
}

namespace {

// gmres and bicgstab (options.solver selects): the optional Nystrom preconditioner, then the
// single-precision refinement or one Krylov solve on the dense or matrix-free operator.
SolveReport SolveKrylovProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  const KrrProblem& p = problem.krr;
  const FixedPointKrr::Options& o = problem.options;
  const kernels::Kernel& state_kernel = problem.kernel.state_kernel();
  Eigen::VectorXd& beta = solution->coefficients;
  SolveReport rep;
  rep.preconditioner = std::string(base::EnumName(o.preconditioner));
  // preconditioner = nystrom: landmarks, the Nystrom system and its LU, before the operator.
  std::unique_ptr<NystromPreconditioner> pre;
  if (o.preconditioner == Preconditioner::kNystrom) {
    const auto t_pre = Clock::now();
    pre = std::make_unique<NystromPreconditioner>(p, state_kernel, o, problem.lambda_n,
                                                  &rep.kernel_evaluations);
    rep.preconditioner_seconds = SecondsSince(t_pre);
    rep.landmarks = pre->landmarks();
  }
  if (o.matrix_free_precision == MatrixFreePrecision::kSingle) {
    if (!state_kernel.SupportsSingleProduct())
      throw Error("matrix_free_precision = single: kernel = " +
                  std::string(base::EnumName(state_kernel.type())) +
                  " has no single-precision product (gaussian, laplace, matern12, matern32 "
                  "and matern52 have)");
    const MatrixFreeOperator single(p, state_kernel, problem.lambda_n, o.gamma,
                                    MatrixFreeOperator::kSingle, problem.comm);
    const MatrixFreeOperator exact(p, state_kernel, problem.lambda_n, o.gamma,
                                   MatrixFreeOperator::kDouble, problem.comm);
    rep.assembly_seconds = SecondsSince(problem.start);
    SolveKrylovMixed(single, exact, p.rewards, o, ws.krylov_basis, beta, rep, pre.get());
  } else {
    const std::unique_ptr<LinearOperator> op = IterativeOperator(problem, ws, rep);
    rep.assembly_seconds = SecondsSince(problem.start);
    SolveKrylov(*op, p.rewards, o, ws.krylov_basis, beta, rep, false, pre.get());
  }
  if (pre) {
    char buf[400];
    std::snprintf(buf, sizeof buf,
                  "; right-preconditioned by nystrom: %lld landmarks (%s, seed %llu), setup "
                  "%.3g s, %d applications, cond(lambda n I + V^T U) ~ %.3g",
                  static_cast<long long>(pre->landmarks()),
                  std::string(base::EnumName(o.landmark_selection)).c_str(),
                  static_cast<unsigned long long>(o.seed), rep.preconditioner_seconds,
                  rep.preconditioner_applies, pre->condition_estimate());
    rep.message += buf;
    if (pre->landmarks() < pre->selected())
      rep.message += " (" + std::to_string(pre->selected() - pre->landmarks()) +
                     " dependent landmarks dropped)";
  }
  return rep;
}

}  // namespace

SolveReport SolveGmresProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  RKHS_CHECK(problem.options.solver == SolverType::kGmres, "gmres row called for another solver");
  return SolveKrylovProblem(problem, ws, solution);
}

SolveReport SolveBicgstabProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  RKHS_CHECK(problem.options.solver == SolverType::kBicgstab,
             "bicgstab row called for another solver");
  return SolveKrylovProblem(problem, ws, solution);
}

}  // namespace rkhs::eval::internal
