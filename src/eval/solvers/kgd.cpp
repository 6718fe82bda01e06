// kgd: kernel gradient descent with its spectral-radius check (docs/design.md §3).
#include "solvers/kgd.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <random>
#include <string>

#include "dense_system.hpp"
#include "solvers/solver_table.hpp"

namespace rkhs::eval::internal {

SpectrumEstimate EstimateSpectrum(const LinearOperator& A,
                                  const Eigen::Ref<const Eigen::VectorXd>& start, int steps,
                                  int* matvecs) {
  SpectrumEstimate est;
  const Eigen::Index n = A.size();
  const Eigen::Index k_max = std::min<Eigen::Index>(steps, n);
  const double start_norm = start.norm();
  if (k_max < 1 || !(start_norm > 0.0)) return est;
  Eigen::MatrixXd V(n, k_max + 1);
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(k_max + 1, k_max);
  V.col(0) = start / start_norm;
  Eigen::VectorXd w(n);
  Eigen::Index k = k_max;
  for (Eigen::Index j = 0; j < k_max; ++j) {
    A.Apply(V.col(j), w);
    ++*matvecs;
    const double wnorm = w.norm();
    if (!std::isfinite(wnorm)) return est;
    // Classical Gram-Schmidt, twice (CGS2): orthogonal to working precision.
    for (int pass = 0; pass < 2; ++pass) {
      const Eigen::VectorXd h = V.leftCols(j + 1).transpose() * w;
      w.noalias() -= V.leftCols(j + 1) * h;
      H.col(j).head(j + 1) += h;
    }
    const double beta = w.norm();
    H(j + 1, j) = beta;
    if (!(beta > 1e-12 * wnorm)) {  // an invariant subspace: its Ritz values are eigenvalues
      k = j + 1;
      est.invariant = true;
      break;
    }
    V.col(j + 1) = w / beta;
  }
  est.steps = static_cast<int>(k);
  est.ritz = Eigen::EigenSolver<Eigen::MatrixXd>(H.topLeftCorner(k, k), false).eigenvalues();
  return est;
}

double SpectralRadiusOf(const SpectrumEstimate& est, double eta) {
  double rho = 0.0;
  for (Eigen::Index i = 0; i < est.ritz.size(); ++i)
    rho = std::max(rho, std::abs(1.0 - eta * est.ritz[i]));
  return rho;
}

double BestStep(const SpectrumEstimate& est) {
  // max_i |1 - eta theta_i| is convex in eta: golden-section search on (0, 2 / |theta|_min].
  double theta_min = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < est.ritz.size(); ++i)
    theta_min = std::min(theta_min, std::abs(est.ritz[i]));
  double lo = 0.0, hi = theta_min > 0.0 ? 2.0 / theta_min : 1.0;
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double a = hi - g * (hi - lo), b = lo + g * (hi - lo);
  double fa = SpectralRadiusOf(est, a), fb = SpectralRadiusOf(est, b);
  for (int it = 0; it < 200; ++it) {
    if (fa <= fb) {
      hi = b, b = a, fb = fa;
      a = hi - g * (hi - lo);
      fa = SpectralRadiusOf(est, a);
    } else {
      lo = a, a = b, fa = fb;
      b = lo + g * (hi - lo);
      fb = SpectralRadiusOf(est, b);
    }
  }
  return 0.5 * (lo + hi);
}

IterativeOutcome Richardson(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                            double eta, const IterativeOptions& options, Eigen::VectorXd& x) {
  IterativeOutcome out;
  if (HandleZeroRightHandSide(b, x, out)) return out;
  const Eigen::Index n = b.size();
  const double bnorm = b.norm();
  x.setZero(n);
  Eigen::VectorXd r = b, best = x, ax(n);
  double rel = 1.0, best_rel = 1.0, checkpoint_rel = 0.0, observed_rho = 0.0;
  bool diverged = false;
  for (int t = 0; t < options.max_matvecs; ++t) {
    x += eta * r;
    A.Apply(x, ax);
    ++out.matvecs;
    ++out.iterations;
    r = b - ax;
    rel = r.norm() / bnorm;
    if (!std::isfinite(rel) || rel > 1e4) {
      diverged = true;
      break;
    }
    if (rel < best_rel) {
      best_rel = rel;
      best = x;
    }
    if (rel <= options.tolerance) break;
    // The residual's mean rate over the last window, extrapolated to the tolerance: the
    // asymptotic rate is the slowest, so the extrapolation errs low, and a count above the cap
    // means the cap will be reached.
    const int every = options.extrapolate_every;
    if (every > 0 && out.iterations % every == 0) {
      if (checkpoint_rel > 0.0 && rel < checkpoint_rel) {
        const double rate = std::log(rel / checkpoint_rel) / every;
        observed_rho = std::exp(rate);
        out.extrapolated_steps =
            std::ceil(out.iterations + std::log(options.tolerance / rel) / rate);
        if (out.extrapolated_steps > options.max_matvecs) {
          out.stopped_early = true;
          break;
        }
      }
      checkpoint_rel = rel;
    }
  }
  if (diverged) {
    x = best;
    out.relative_residual = best_rel;
    out.termination = Termination::kRefusedDivergent;
    out.message = "diverged after " + std::to_string(out.iterations) +
                  " steps (residual grew past 1e4 ||r||): the step eta = " + Sci(eta) +
                  " is too large for this system or the system has eigenvalues with negative "
                  "real part (increase lambda)";
    return out;
  }
  out.relative_residual = rel;
  out.converged = rel <= options.tolerance;
  out.termination = out.converged ? Termination::kConverged : Termination::kMaxIterations;
  out.message = out.converged ? "converged: relative residual " + Sci(rel) + " <= tolerance " +
                                    Sci(options.tolerance)
                              : "not converged: relative residual " + Sci(rel) + " after " +
                                    std::to_string(out.iterations) + " steps (tolerance " +
                                    Sci(options.tolerance) + ")";
  if (out.stopped_early)
    out.message += ": stopped early, the residual's rate over the last " +
                   std::to_string(options.extrapolate_every) + " steps (1 - " +
                   Sci(1.0 - observed_rho) + " per step) needs ~" + Sci(out.extrapolated_steps) +
                   " steps for the tolerance, more than the cap " +
                   std::to_string(options.max_matvecs) + "; increase lambda or use gmres";
  return out;
}

void SolveKernelGd(const LinearOperator& A, const Eigen::VectorXd& rewards, double lambda_n,
                   const FixedPointKrr::Options& o, Eigen::VectorXd& beta, SolveReport& rep) {
  const double n = static_cast<double>(A.size());
  int matvecs = 0;
  double eta = o.eta > 0.0 ? o.eta : 1.0 / n;
  // The iteration cap T = c log n (Options::max_iterations).
  const double alpha = eta * lambda_n;
  int cap = o.max_iterations;
  std::string cap_note;
  if (cap == 0) {
    const double log_n = std::log(std::max(n, 2.0));
    const double c = alpha > 0.0 ? 2.0 / alpha * std::max(3.0, std::log(1.0 / o.tolerance) / log_n)
                                 : std::numeric_limits<double>::infinity();
    const double t = std::ceil(c * log_n);
    cap = static_cast<int>(std::clamp(std::isfinite(t) ? t : 1e5, 1000.0, 1e5));
    cap_note = ", T = " + std::to_string(cap) +
               " (c log n, c = (2/alpha) max(3, log(1/tol)/log n) = " + Sci(c) +
               ", clamped to [1000, 100000])";
  }
  // A refusal before iterating: beta = 0 is returned, never a diverging iterate.
  auto refuse = [&](Termination why, const std::string& message, double rho) {
    rep.spectral_radius = rho;
    rep.eta = eta;
    rep.iterations = 0;
    beta = Eigen::VectorXd::Zero(A.size());
    rep.relative_residual = 1.0;
    rep.kernel_evaluations += A.KernelEvaluationsPerApply() * matvecs;
    rep.SetTermination(why);
    rep.message = message + (o.matrix_free ? " (matrix-free)" : "");
  };
  const SpectrumEstimate est = EstimateSpectrum(A, rewards, o.kgd_arnoldi_steps, &matvecs);
  double rho = 0.0;
  std::string note;
  if (est.ritz.size() > 0) {
    double min_re = std::numeric_limits<double>::infinity(), max_abs = 0.0;
    for (Eigen::Index i = 0; i < est.ritz.size(); ++i) {
      min_re = std::min(min_re, est.ritz[i].real());
      max_abs = std::max(max_abs, std::abs(est.ritz[i]));
    }
    const std::string where = " (" + std::to_string(est.steps) + " Arnoldi steps from r" +
                              (est.invariant ? ", an invariant subspace: exact" : "") + ")";
    if (!(min_re > 1e-14 * max_abs)) {
      refuse(Termination::kRefusedDivergent,
             "kgd refused: A = K + lambda n I - gamma C has an eigenvalue with real part ~ " +
                 Sci(min_re) + " <= 0" + where + ", so no step size converges; increase lambda",
             SpectralRadiusOf(est, eta));
      return;
    }
    rho = SpectralRadiusOf(est, eta);
    if (!(rho < 1.0)) {
      const double best = BestStep(est);
      const double best_rho = SpectralRadiusOf(est, best);
      if (o.kgd_auto_eta && best_rho < 1.0) {
        note = "; kgd_auto_eta: eta = " + Sci(eta) + " had spectral radius ~ " + Sci(rho) +
               ", using eta = " + Sci(best);
        eta = best;
        rho = best_rho;
      } else {
        refuse(Termination::kRefusedDivergent,
               "kgd refused: the estimated spectral radius of I - eta A is " + Sci(rho) +
                   " >= 1 for eta = " + Sci(eta) + " (eta n = " + Sci(eta * n) + ")" + where +
                   ", so the iteration diverges; the best step is eta ~ " + Sci(best) +
                   " (spectral radius ~ " + Sci(best_rho) + "): set eta or kgd_auto_eta = true",
               rho);
        return;
      }
    }
    // The steps the tolerance needs at the asymptotic rate rho: past the automatic cap the fit
    // is refused early; an explicit max_iterations is run as asked (truncated TD), the
    // prediction said in the message.
    const double needed = std::ceil(std::log(o.tolerance) / std::log(rho));
    rep.predicted_iterations = needed;
    note += "; predicted steps for the tolerance ~" + Sci(needed);
    if (needed > static_cast<double>(cap) && o.max_iterations == 0) {
      refuse(Termination::kMaxIterations,
             "kgd refused before iterating: spectral radius ~ " + Sci(rho) +
                 " for eta = " + Sci(eta) + where + " needs ~" + Sci(needed) +
                 " steps for tolerance " + Sci(o.tolerance) + ", more than the cap " +
                 std::to_string(cap) + "; increase lambda (min Re mu ~ " + Sci(min_re) +
                 "), raise max_iterations, or use gmres",
             rho);
      return;
    }
  }
  IterativeOptions it;
  it.tolerance = o.tolerance;
  it.max_matvecs = cap;
  // The automatic cap is also watched while iterating (the Ritz estimate can miss the slowest
  // modes): 10 windows, so a hopeless fit stops after 20% of the cap at the earliest.
  if (o.max_iterations == 0) it.extrapolate_every = std::max(1, cap / 10);
  IterativeOutcome out = Richardson(A, rewards, eta, it, beta);
  if (out.stopped_early) rep.predicted_iterations = out.extrapolated_steps;
  rep.spectral_radius = rho;
  rep.eta = eta;
  rep.iterations = out.iterations;
  matvecs += out.matvecs;
  rep.kernel_evaluations += A.KernelEvaluationsPerApply() * matvecs;
  rep.relative_residual = out.relative_residual;
  rep.SetTermination(out.termination);
  rep.message = out.message + "; eta = " + Sci(eta) + ", spectral radius ~ " + Sci(rho) +
                " (Ritz values of " + std::to_string(est.steps) + " Arnoldi steps)" + cap_note +
                note + (o.matrix_free ? " (matrix-free)" : "");
}

SolveReport SolveKgdProblem(const Problem& problem, Workspace& ws, Solution* solution) {
  SolveReport rep;
  const std::unique_ptr<LinearOperator> op = IterativeOperator(problem, ws, rep);
  rep.assembly_seconds = SecondsSince(problem.start);
  SolveKernelGd(*op, problem.krr.rewards, problem.lambda_n, problem.options, solution->coefficients,
                rep);
  return rep;
}

}  // namespace rkhs::eval::internal
