// kgd: kernel gradient descent with its spectral-radius check (DESIGN.md section 3).
#include "solvers/kgd.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

namespace rkhs::eval::internal {
namespace {

double PowerIteration(const LinearOperator& A, double eta, bool shifted, int iterations,
                      std::uint64_t seed, int* matvecs) {
  const Eigen::Index n = A.size();
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::normal_distribution<double> normal;
  Eigen::VectorXd x(n), y(n);
  for (Eigen::Index i = 0; i < n; ++i) x[i] = normal(rng);
  x.normalize();
  const int K = std::max(2, iterations);
  double log_growth = 0.0;
  int counted = 0;
  for (int k = 0; k < K; ++k) {
    A.Apply(x, y);
    ++*matvecs;
    if (shifted) y = x - eta * y;
    const double norm = y.norm();
    if (!std::isfinite(norm)) return std::numeric_limits<double>::infinity();
    if (norm == 0.0) return 0.0;  // x is in the null space of B: B is nilpotent on this orbit
    if (k >= K / 2) {
      log_growth += std::log(norm);
      ++counted;
    }
    x = y / norm;
  }
  return std::exp(log_growth / counted);
}

}  // namespace

double EstimateSpectralRadius(const LinearOperator& A, double eta, int iterations,
                              std::uint64_t seed, int* matvecs) {
  return PowerIteration(A, eta, true, iterations, seed, matvecs);
}

double EstimateLargestEigenvalueModulus(const LinearOperator& A, int iterations, std::uint64_t seed,
                                        int* matvecs) {
  return PowerIteration(A, 0.0, false, iterations, seed, matvecs);
}

IterativeOutcome Richardson(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                            double eta, const IterativeOptions& options, Eigen::VectorXd& x) {
  IterativeOutcome out;
  if (HandleZeroRightHandSide(b, x, out)) return out;
  const Eigen::Index n = b.size();
  const double bnorm = b.norm();
  x.setZero(n);
  Eigen::VectorXd r = b, best = x, ax(n);
  double rel = 1.0, best_rel = 1.0;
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
  return out;
}

void SolveKernelGd(const LinearOperator& A, const Eigen::VectorXd& rewards, double lambda_n,
                   const FixedPointKrr::Options& o, Eigen::VectorXd& beta, SolveReport& rep) {
  const double n = static_cast<double>(A.size());
  int matvecs = 0;
  double eta = o.eta > 0.0 ? o.eta : 1.0 / n;
  double rho = EstimateSpectralRadius(A, eta, o.kgd_power_iterations, o.seed, &matvecs);
  std::string note;
  if (!(rho < 1.0)) {
    // |mu|_max(A) by power iteration; eta = 1 / |mu|_max keeps |1 - eta mu| < 1 for every
    // eigenvalue in the right half-plane of modulus <= |mu|_max with |Im mu| moderate.
    const double mu_max =
        EstimateLargestEigenvalueModulus(A, o.kgd_power_iterations, o.seed, &matvecs);
    const double safe_eta = 1.0 / mu_max;
    const double safe_rho =
        EstimateSpectralRadius(A, safe_eta, o.kgd_power_iterations, o.seed, &matvecs);
    if (o.kgd_auto_eta && safe_rho < 1.0) {
      note = "; kgd_auto_eta: eta = " + Sci(eta) + " had spectral radius ~ " + Sci(rho) +
             ", using eta = 1/|mu|_max = " + Sci(safe_eta);
      eta = safe_eta;
      rho = safe_rho;
    } else {
      // Refused before iterating: beta = 0 is returned, never a diverging iterate.
      rep.spectral_radius = rho;
      rep.eta = eta;
      rep.iterations = 0;
      beta = Eigen::VectorXd::Zero(A.size());
      rep.relative_residual = 1.0;
      rep.SetTermination(Termination::kRefusedDivergent);
      if (safe_rho < 1.0)
        rep.message =
            "kgd refused: the estimated spectral radius of I - eta A is " + Sci(rho) +
            " >= 1 for eta = " + Sci(eta) + " (eta n = " + Sci(eta * n) +
            "), so the iteration diverges; a safe step is eta ~ 1/|mu|_max = " + Sci(safe_eta) +
            " (spectral radius ~ " + Sci(safe_rho) + "): set eta or kgd_auto_eta = true";
      else
        rep.message = "kgd refused: the estimated spectral radius of I - eta A is " + Sci(rho) +
                      " >= 1 for eta = " + Sci(eta) + " and still " + Sci(safe_rho) +
                      " for eta = 1/|mu|_max = " + Sci(safe_eta) +
                      ": A = K + lambda n I - gamma C seems to have eigenvalues with "
                      "non-positive real part, no step size converges; increase lambda";
      return;
    }
  }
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
  IterativeOptions it;
  it.tolerance = o.tolerance;
  it.max_matvecs = cap;
  IterativeOutcome out = Richardson(A, rewards, eta, it, beta);
  rep.spectral_radius = rho;
  rep.eta = eta;
  rep.iterations = out.iterations;
  matvecs += out.matvecs;
  rep.kernel_evaluations += A.KernelEvaluationsPerApply() * matvecs;
  rep.relative_residual = out.relative_residual;
  rep.SetTermination(out.termination);
  rep.message = out.message + "; eta = " + Sci(eta) + ", spectral radius ~ " + Sci(rho) +
                " (power iteration, " + std::to_string(o.kgd_power_iterations) + " steps)" +
                cap_note + note + (o.matrix_free ? " (matrix-free)" : "");
}

}  // namespace rkhs::eval::internal
