// Lanczos with full reorthogonalization for extreme (generalized) eigenvalues, and projected
// preconditioned conjugate gradients (the header's file comment has the method).
#include "rkhs/irl/lanczos.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/memory.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::irl {

Eigen::VectorXd ProjectOut(const Eigen::Ref<const Eigen::MatrixXd>& null_directions,
                           const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (null_directions.cols() == 0) return v;
  return v - null_directions * (null_directions.transpose() * v);
}

const base::OptionSchema<LanczosOptions>& LanczosOptions::Schema() {
  using O = LanczosOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("max_steps", &O::max_steps,
               "Lanczos steps cap (the basis holds max_steps vectors of d doubles)",
               base::InRange(1, 100000))
          .Add("tolerance", &O::tolerance,
               "both extreme Ritz values converged at |beta_k e_k^T y| <= this |theta|",
               base::InRange(1e-15, 1e-1))
          .Add("seed", &O::seed, "the start vector's pseudo-random entries");
  return schema;
}

bool LanczosOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

Eigen::VectorXd LanczosReport::ConvergedValues(double tolerance) const {
  std::vector<double> kept;
  const Eigen::Index k = ritz_values.size();
  for (Eigen::Index i = 0; i < k; ++i)
    if (i == 0 || i == k - 1 || residuals(i) <= tolerance * std::abs(ritz_values(i)))
      kept.push_back(ritz_values(i));
  return Eigen::Map<const Eigen::VectorXd>(kept.data(), static_cast<Eigen::Index>(kept.size()));
}

LanczosReport LanczosExtremeEigenvalues(const VectorOperator& a, Eigen::Index dimension,
                                        const Eigen::Ref<const Eigen::MatrixXd>& null_directions,
                                        const LanczosOptions& options, const VectorOperator& b,
                                        const VectorOperator& solve_b) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("lanczos: " + why);
  if (dimension < 1) throw Error("lanczos: the dimension must be >= 1");
  if (static_cast<bool>(b) != static_cast<bool>(solve_b))
    throw Error("lanczos: the generalized problem needs both B's product and its solve");
  RKHS_CHECK(null_directions.rows() == dimension || null_directions.cols() == 0,
             "lanczos: null directions' length");
  const Eigen::Index free = dimension - null_directions.cols();
  if (free < 1) throw Error("lanczos: the null directions leave no subspace");
  const bool generalized = static_cast<bool>(b);
  const Eigen::Index steps = std::min<Eigen::Index>(options.max_steps, free);
  // The basis: refused before allocating when it does not fit (at d = 4e5, 300 steps are 1 GB).
  base::CheckMemory(static_cast<double>(steps) * static_cast<double>(dimension) * sizeof(double),
                    "lanczos (" + std::to_string(steps) + " basis vectors of d = " +
                        std::to_string(dimension) + " doubles)");
  Eigen::MatrixXd q(dimension, steps);
  auto apply_b = [&](const Eigen::VectorXd& v) { return generalized ? b(v) : v; };
  auto b_norm = [&](const Eigen::VectorXd& v) {
    const double n2 = v.dot(apply_b(v));
    return n2 > 0.0 && std::isfinite(n2) ? std::sqrt(n2) : -1.0;
  };

  LanczosReport r;
  r.termination = tabular::Termination::kMaxIterations;
  std::mt19937_64 rng = base::MakeGenerator(options.seed);
  Eigen::VectorXd v(dimension);
  for (Eigen::Index i = 0; i < dimension; ++i) v(i) = base::UniformReal(rng, -1.0, 1.0);
  v = ProjectOut(null_directions, v);
  double norm = b_norm(v);
  if (!(norm > 0.0)) {
    r.message = "B is not positive definite along the start vector";
    r.termination = tabular::Termination::kNumericalFailure;
    return r;
  }
  v /= norm;
  Eigen::VectorXd alpha(steps), beta(steps);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> tri;
  for (Eigen::Index j = 0; j < steps; ++j) {
    q.col(j) = v;
    const Eigen::VectorXd av = a(v);
    alpha(j) = v.dot(av);
    Eigen::VectorXd w = ProjectOut(null_directions, generalized ? solve_b(av) : av);
    w -= alpha(j) * v;
    if (j > 0) w -= beta(j - 1) * q.col(j - 1);
    // Full reorthogonalization in the B-inner product, two passes.
    const auto basis = q.leftCols(j + 1);
    for (int pass = 0; pass < 2; ++pass) {
      const Eigen::VectorXd c = basis.transpose() * apply_b(w);
      w -= basis * c;
    }
    w = ProjectOut(null_directions, w);
    const double bw = w.dot(apply_b(w));
    if (!std::isfinite(alpha(j)) || !std::isfinite(bw)) {
      r.termination = tabular::Termination::kNumericalFailure;
      r.message = "a non-finite product at step " + std::to_string(j + 1);
      r.steps = static_cast<int>(j);
      break;
    }
    beta(j) = std::sqrt(std::max(bw, 0.0));
    r.steps = static_cast<int>(j + 1);
    tri.computeFromTridiagonal(alpha.head(j + 1), beta.head(j), Eigen::ComputeEigenvectors);
    r.ritz_values = tri.eigenvalues();
    r.residuals = (beta(j) * tri.eigenvectors().row(j)).cwiseAbs().transpose();
    const double scale = r.ritz_values.cwiseAbs().maxCoeff();
    const Eigen::Index last = r.ritz_values.size() - 1;
    const bool extremes =
        r.residuals(0) <= options.tolerance * std::abs(r.ritz_values(0)) &&
        r.residuals(last) <= options.tolerance * std::abs(r.ritz_values(last));
    // beta_k at round-off (or all of U spanned): Q_k is an invariant subspace.
    const bool invariant = beta(j) <= 1e-14 * scale || j + 1 == free;
    if (extremes || invariant) {
      r.termination = tabular::Termination::kConverged;
      if (invariant) r.residuals.setZero();
      break;
    }
    v = w / beta(j);
  }
  if (r.termination == tabular::Termination::kMaxIterations)
    r.message = "max_steps = " + std::to_string(options.max_steps) +
                " used up before both extremes converged";
  if (r.ritz_values.size() == 0) {
    r.termination = tabular::Termination::kNumericalFailure;
    if (r.message.empty()) r.message = "no Lanczos step";
  }
  return r;
}

PcgResult PreconditionedConjugateGradient(const VectorOperator& a,
                                          const Eigen::Ref<const Eigen::VectorXd>& diagonal,
                                          const Eigen::Ref<const Eigen::VectorXd>& b, double target,
                                          int max_iterations,
                                          const Eigen::Ref<const Eigen::MatrixXd>& null_directions) {
  RKHS_CHECK(diagonal.size() == b.size(), "preconditioner length");
  // Directions no weight reaches carry no curvature: a floor keeps D^{-1} finite.
  const Eigen::VectorXd d =
      diagonal.cwiseMax(1e-12 * std::max(diagonal.maxCoeff(), 1e-300));
  PcgResult out;
  out.x = Eigen::VectorXd::Zero(b.size());
  Eigen::VectorXd res = ProjectOut(null_directions, b);
  out.residual_norm = res.norm();
  Eigen::VectorXd z = ProjectOut(null_directions, res.cwiseQuotient(d));
  Eigen::VectorXd dir = z;
  double rz = res.dot(z);
  for (int k = 0; k < max_iterations; ++k) {
    const Eigen::VectorXd ad = ProjectOut(null_directions, a(dir));
    ++out.products;
    const double curvature = dir.dot(ad);
    if (!(curvature > 0.0) || !std::isfinite(curvature)) {
      out.breakdown = true;
      break;
    }
    const double step = rz / curvature;
    out.x += step * dir;
    res -= step * ad;
    out.residual_norm = res.norm();
    if (out.residual_norm <= target) {
      out.converged = true;
      break;
    }
    z = ProjectOut(null_directions, res.cwiseQuotient(d));
    const double rz_next = res.dot(z);
    dir = z + (rz_next / rz) * dir;
    rz = rz_next;
  }
  return out;
}

}  // namespace rkhs::irl
