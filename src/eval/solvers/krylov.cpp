#include "solvers/krylov.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

namespace rkhs::eval::internal {
namespace {

std::string Format(double v) {
  std::ostringstream os;
  os.precision(3);
  os << v;
  return os.str();
}

// ||b - A x|| / bnorm into r (the residual vector); one product.
double TrueResidual(const LinearOperator& A, const Eigen::Ref<const Eigen::VectorXd>& b,
                    const Eigen::VectorXd& x, double bnorm, Eigen::VectorXd& r, int& matvecs) {
  A.Apply(x, r);
  ++matvecs;
  r = b - r;
  return r.norm() / bnorm;
}

// b = 0 has the exact solution x = 0.
bool HandleZeroRightHandSide(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::VectorXd& x,
                             IterativeOutcome& out) {
  if (b.norm() > 0.0) return false;
  x.setZero(b.size());
  out.converged = true;
  out.relative_residual = 0.0;
  out.message = "zero right-hand side: x = 0";
  return true;
}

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
    out.message = "diverged after " + std::to_string(out.iterations) +
                  " steps (residual grew past 1e4 ||r||): the step eta = " + Format(eta) +
                  " is too large for this system or the system has eigenvalues with negative "
                  "real part (increase lambda)";
    return out;
  }
  out.relative_residual = rel;
  out.converged = rel <= options.tolerance;
  out.message = out.converged ? "converged: relative residual " + Format(rel) + " <= tolerance " +
                                    Format(options.tolerance)
                              : "not converged: relative residual " + Format(rel) + " after " +
                                    std::to_string(out.iterations) + " steps (tolerance " +
                                    Format(options.tolerance) + ")";
  return out;
}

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
  while (true) {
    if (!std::isfinite(rel)) {
      why_stopped = "non-finite residual";
      break;
    }
    if (rel <= options.tolerance) break;
    if (out.matvecs >= options.max_matvecs) {
      why_stopped = "reached the cap of " + std::to_string(options.max_matvecs) + " products";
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
      break;
    }
    // Singular Hessenberg diagonal: the least-squares problem has no unique solution.
    const auto R = H.topLeftCorner(j, j);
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
  }
  if (!x.allFinite()) {
    x.setZero(n);
    rel = 1.0;
    why_stopped = "non-finite iterate (reset to 0)";
  }
  out.relative_residual = rel;
  out.converged = rel <= options.tolerance;
  out.message = out.converged ? "converged: relative residual " + Format(rel) + " <= tolerance " +
                                    Format(options.tolerance)
                              : "not converged (" + why_stopped + "): relative residual " +
                                    Format(rel) + ", tolerance " + Format(options.tolerance);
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
    }
  }
  out.relative_residual = rel;
  out.converged = rel <= options.tolerance;
  out.message = out.converged ? "converged: relative residual " + Format(rel) + " <= tolerance " +
                                    Format(options.tolerance)
                              : "not converged (" + why_stopped + "): relative residual " +
                                    Format(rel) + ", tolerance " + Format(options.tolerance);
  return out;
}

}  // namespace rkhs::eval::internal
