// Fisher matrices, the exact dual Hessian, their integrals by Gauss-Legendre quadrature, and the
// condition numbers of seed 000 on the identifiable subspace.
#include "rkhs/irl/geometry.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/memory.hpp"
#include "rkhs/irl/dual_newton.hpp"
#include "rkhs/irl/features.hpp"
#include "rkhs/tabular/occupancy_solver.hpp"

namespace rkhs::irl {
namespace {

std::string StateAction(Eigen::Index s, Eigen::Index a) {
  return "(state " + std::to_string(s) + ", action " + std::to_string(a) + ")";
}

// `matrices`: the (S A) x (S A) matrices of doubles the computation holds at its peak.
void CheckDense(const tabular::TabularMdp& mdp, const char* what, int matrices) {
  const long long n = static_cast<long long>(mdp.num_states) * mdp.num_actions;
  if (n > kMaxDensePairs) {
    throw Error(std::string(what) + ": S * A = " + std::to_string(n) +
                " pairs; dense geometry is limited to " + std::to_string(kMaxDensePairs));
  }
  // At S A = 20000 one matrix is 3.2 GB: refused before allocating, not by std::bad_alloc.
  base::CheckMemory(static_cast<double>(matrices) * static_cast<double>(n) *
                        static_cast<double>(n) * sizeof(double),
                    std::string(what) + " (S * A = " + std::to_string(n) + " pairs, " +
                        std::to_string(matrices) + " dense matrices of (S A)^2 doubles)");
}

}  // namespace

Quadrature GaussLegendre(int order) {
  if (order < 1 || order > 200)
    throw Error(FieldValue("quadrature_order", order) + ": must be in [1, 200]");
  Quadrature q;
  q.nodes.resize(order);
  q.weights.resize(order);
  const int n = order;
  for (int i = 0; i < (n + 1) / 2; ++i) {
    // Newton's method on P_n from the Chebyshev-like guess (Abramowitz & Stegun 25.4.29 roots).
    double x = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5));
    double dp = 1.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0, p1 = x;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      const double pn = n == 1 ? x : p1;
      const double pn1 = n == 1 ? 1.0 : p0;
      dp = n * (x * pn - pn1) / (x * x - 1.0);
      const double dx = pn / dp;
      x -= dx;
      if (std::abs(dx) < 1e-16) break;
    }
    // Recompute the derivative at the converged root.
    double p0 = 1.0, p1 = x;
    for (int k = 2; k <= n; ++k) {
      const double p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
      p0 = p1;
      p1 = p2;
    }
    dp = n == 1 ? 1.0 : n * (x * p1 - p0) / (x * x - 1.0);
    const double w = 2.0 / ((1.0 - x * x) * dp * dp);
    // Map [-1, 1] to [0, 1]: t = (1 - x) / 2 ascending for descending x; weights halve.
    q.nodes(i) = 0.5 * (1.0 - x);
    q.nodes(n - 1 - i) = 0.5 * (1.0 + x);
    q.weights(i) = q.weights(n - 1 - i) = 0.5 * w;
  }
  if (n % 2 == 1) q.nodes(n / 2) = 0.5;
  return q;
}

Eigen::MatrixXd FisherInformation(const tabular::TabularMdp& mdp,
                                  const Eigen::Ref<const Eigen::MatrixXd>& rho) {
  const Eigen::VectorXd p = FlattenStateAction(rho);
  if (mdp.one_hot_features()) {
    CheckDense(mdp, "FisherInformation", 2);
    Eigen::MatrixXd f = -p * p.transpose();
    f.diagonal() += p;
    return f;
  }
  const Eigen::MatrixXd& psi = mdp.features;
  const Eigen::VectorXd mean = psi.transpose() * p;
  return psi.transpose() * p.asDiagonal() * psi - mean * mean.transpose();
}

namespace {

// The e-geodesic's normalized occupancies rho_tau ∝ from^{1-tau} to^tau at the nodes.
std::vector<Eigen::MatrixXd> GeodesicOccupancies(const Eigen::Ref<const Eigen::MatrixXd>& from,
                                                 const Eigen::Ref<const Eigen::MatrixXd>& to,
                                                 const Quadrature& q) {
  const Eigen::Index ns = from.rows(), na = from.cols();
  Eigen::MatrixXd log_from = Eigen::MatrixXd::Zero(ns, na), log_to = log_from;
  Eigen::MatrixXd support = Eigen::MatrixXd::Zero(ns, na);
  for (Eigen::Index s = 0; s < ns; ++s) {
    for (Eigen::Index a = 0; a < na; ++a) {
      const bool f = from(s, a) > 0.0, t = to(s, a) > 0.0;
      if (f != t) {
        throw Error("integral FIM: the occupancies disagree on the support at " +
                    StateAction(s, a) + " (one is 0): the e-geodesic between them is undefined");
      }
      if (!f) continue;
      support(s, a) = 1.0;
      log_from(s, a) = std::log(from(s, a));
      log_to(s, a) = std::log(to(s, a));
    }
  }
  std::vector<Eigen::MatrixXd> rhos;
  for (Eigen::Index k = 0; k < q.nodes.size(); ++k) {
    const double tau = q.nodes(k);
    Eigen::MatrixXd l = (1.0 - tau) * log_from + tau * log_to;
    double m = -std::numeric_limits<double>::infinity();
    for (Eigen::Index s = 0; s < ns; ++s)
      for (Eigen::Index a = 0; a < na; ++a)
        if (support(s, a) > 0.0) m = std::max(m, l(s, a));
    Eigen::MatrixXd rho = ((l.array() - m).exp() * support.array()).matrix();
    rho /= rho.sum();
    rhos.push_back(std::move(rho));
  }
  return rhos;
}

}  // namespace

Eigen::MatrixXd IntegralFim(const tabular::TabularMdp& mdp,
                            const Eigen::Ref<const Eigen::MatrixXd>& from,
                            const Eigen::Ref<const Eigen::MatrixXd>& to, int order) {
  const Quadrature q = GaussLegendre(order);
  const std::vector<Eigen::MatrixXd> rhos = GeodesicOccupancies(from, to, q);
  const Eigen::Index d = mdp.feature_dim();
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(d, d);
  for (Eigen::Index k = 0; k < q.nodes.size(); ++k)
    h += q.weights(k) * FisherInformation(mdp, rhos[static_cast<std::size_t>(k)]);
  return h;
}

Eigen::MatrixXd OccupancyJacobian(const tabular::TabularMdp& mdp, const DualEvaluation& e) {
  CheckDense(mdp, "OccupancyJacobian", 4);
  const int ns = mdp.num_states, na = mdp.num_actions;
  const Eigen::Index n = static_cast<Eigen::Index>(ns) * na;
  const Eigen::VectorXd pi = FlattenStateAction(e.values.policy);
  const Eigen::VectorXd& rho_s = e.state_occupancy;
  const Eigen::MatrixXd p = Eigen::MatrixXd(mdp.transitions);  // N x S
  const Eigen::MatrixXd p_pi = Eigen::MatrixXd(tabular::PolicyTransitions(mdp, e.values.policy));
  const Eigen::MatrixXd m_mat = Eigen::MatrixXd::Identity(ns, ns) - mdp.gamma * p_pi;
  const Eigen::PartialPivLU<Eigen::MatrixXd> lu(m_mat);
  const Eigen::PartialPivLU<Eigen::MatrixXd> lu_t(Eigen::MatrixXd(m_mat.transpose()));
  // dV / dr = (I - gamma P_pi)^{-1} Pi, Pi(s, n) = pi(n) [s(n) = s].
  Eigen::MatrixXd pi_mat = Eigen::MatrixXd::Zero(ns, n);
  for (Eigen::Index k = 0; k < n; ++k) pi_mat(k / na, k) = pi(k);
  const Eigen::MatrixXd dv = lu.solve(pi_mat);  // S x N
  // d log pi / d r = dQ / dr - dV(s) / dr, dQ / dr = I + gamma P dV / dr.
  Eigen::MatrixXd dl = mdp.gamma * p * dv;  // N x N
  dl.diagonal().array() += 1.0;
  for (Eigen::Index k = 0; k < n; ++k) dl.row(k) -= dv.row(k / na);
  const Eigen::MatrixXd dpi = pi.asDiagonal() * dl;  // d pi / d r
  // d rho_s / d r = gamma (I - gamma P_pi^T)^{-1} P^T diag(rho_s(s(n))) d pi / d r.
  Eigen::VectorXd rho_rep(n);
  for (Eigen::Index k = 0; k < n; ++k) rho_rep(k) = rho_s(k / na);
  const Eigen::MatrixXd drho_s =
      mdp.gamma * lu_t.solve(Eigen::MatrixXd(p.transpose() * rho_rep.asDiagonal() * dpi));
  // d rho(s, a) = pi(a|s) d rho_s(s) + rho_s(s) d pi(a|s).
  Eigen::MatrixXd j = rho_rep.asDiagonal() * dpi;
  for (Eigen::Index k = 0; k < n; ++k) j.row(k) += pi(k) * drho_s.row(k / na);
  return j;
}

Eigen::MatrixXd RewardFisherInformation(const tabular::TabularMdp& mdp, const DualEvaluation& e) {
  const Eigen::MatrixXd j = OccupancyJacobian(mdp, e);
  // Row x of J Psi is grad_theta rho(x); the score is that row over rho(x).
  Eigen::MatrixXd score = mdp.one_hot_features() ? j : Eigen::MatrixXd(j * mdp.features);
  const Eigen::VectorXd rho = FlattenStateAction(e.occupancy);
  for (Eigen::Index x = 0; x < rho.size(); ++x) {
    if (rho(x) > 0.0) {
      score.row(x) /= std::sqrt(rho(x));  // sqrt(rho) times the score: F = S^T S
    } else {
      score.row(x).setZero();
    }
  }
  const Eigen::MatrixXd f = score.transpose() * score;
  return 0.5 * (f + f.transpose());
}

Eigen::VectorXd PseudoInverseSolve(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                   const Eigen::Ref<const Eigen::VectorXd>& g) {
  RKHS_CHECK(a.rows() == a.cols() && a.rows() == g.size(), "PseudoInverseSolve shapes");
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(a);
  const Eigen::VectorXd& lambda = eig.eigenvalues();
  const double cut = lambda.size() > 0 ? 1e-9 * std::max(lambda.maxCoeff(), 0.0) : 0.0;
  Eigen::VectorXd coef = eig.eigenvectors().transpose() * g;
  for (Eigen::Index k = 0; k < coef.size(); ++k)
    coef(k) = lambda(k) > cut && lambda(k) > 0.0 ? coef(k) / lambda(k) : 0.0;
  return eig.eigenvectors() * coef;
}

Eigen::MatrixXd DualHessian(const tabular::TabularMdp& mdp, const DualEvaluation& e) {
  if (!e.has_dual) throw Error("the dual Hessian needs expert_occupancy");
  const Eigen::MatrixXd j = OccupancyJacobian(mdp, e);
  Eigen::MatrixXd h = FisherInformation(mdp, e.target_occupancy) / mdp.beta;
  if (mdp.one_hot_features()) {
    h += j;
  } else {
    h += mdp.features.transpose() * j * mdp.features;
  }
  return 0.5 * (h + h.transpose());  // symmetric to round-off; remove the asymmetric round-off
}

Eigen::MatrixXd IntegralHessian(const tabular::TabularMdp& mdp,
                                const Eigen::Ref<const Eigen::VectorXd>& from,
                                const Eigen::Ref<const Eigen::VectorXd>& to, int order,
                                const DualOptions& options) {
  const Quadrature q = GaussLegendre(order);
  const Eigen::Index d = mdp.feature_dim();
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(d, d);
  Eigen::VectorXd warm;
  for (Eigen::Index k = 0; k < q.nodes.size(); ++k) {
    const Eigen::VectorXd theta = from + q.nodes(k) * (to - from);
    const DualEvaluation e = EvaluateDual(mdp, theta, options, warm.size() ? &warm : nullptr);
    warm = e.values.v;
    h += q.weights(k) * DualHessian(mdp, e);
  }
  return h;
}

Eigen::VectorXd SubspaceSolve(const Eigen::Ref<const Eigen::MatrixXd>& a,
                              const Eigen::Ref<const Eigen::MatrixXd>& u,
                              const Eigen::Ref<const Eigen::VectorXd>& g) {
  const Eigen::MatrixXd reduced = u.transpose() * a * u;
  return u * reduced.ldlt().solve(u.transpose() * g);
}

Eigen::VectorXd SubspaceEigenvalues(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                    const Eigen::Ref<const Eigen::MatrixXd>& u) {
  Eigen::MatrixXd reduced = u.transpose() * a * u;
  reduced = 0.5 * (reduced + reduced.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(reduced, Eigen::EigenvaluesOnly);
  return es.eigenvalues();
}

Eigen::VectorXd GeneralizedSubspaceEigenvalues(const Eigen::Ref<const Eigen::MatrixXd>& a,
                                               const Eigen::Ref<const Eigen::MatrixXd>& b,
                                               const Eigen::Ref<const Eigen::MatrixXd>& u) {
  Eigen::MatrixXd ra = u.transpose() * a * u, rb = u.transpose() * b * u;
  ra = 0.5 * (ra + ra.transpose());
  rb = 0.5 * (rb + rb.transpose());
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> es(ra, rb, Eigen::EigenvaluesOnly);
  if (es.info() != Eigen::Success)
    throw Error("generalized eigenproblem failed: the metric is not positive definite on U");
  return es.eigenvalues();
}

const base::OptionSchema<GeometryOptions>& GeometryOptions::Schema() {
  using O = GeometryOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("quadrature_order", &O::quadrature_order,
               "Gauss-Legendre nodes for the integral FIM H and the integral Hessian Hbar",
               base::InRange(1, 200))
          .Add("method", &O::method,
               "eigenvalues: dense (d x d matrices, S A <= 20000) or lanczos (Hessian- and "
               "FIM-vector products, any size)")
          .Nest("lanczos", &O::lanczos, LanczosOptions::Schema())
          .Add("product_tolerance", &O::product_tolerance,
               "lanczos with dual.occupancy.method anderson: the Hessian products' solves' "
               "relative bound",
               base::InRange(1e-15, 1e-2))
          .Add("cg_tolerance", &O::cg_tolerance,
               "lanczos: the H^-1 solves' conjugate gradients stop at |residual| <= this |rhs|",
               base::InRange(1e-15, 1e-2))
          .Add("max_cg_iterations", &O::max_cg_iterations,
               "lanczos: the H^-1 solves' iterations cap", base::InRange(1, 10000000))
          .Nest("dual", &O::dual, DualOptions::Schema());
  return schema;
}

bool GeometryOptions::IsValid(std::string* why) const { return Schema().Validate(*this, why); }

Eigen::VectorXd FunctionalDirection(const tabular::TabularMdp& mdp, const DualEvaluation& e) {
  if (mdp.expert_occupancy.size() == 0) throw Error("the functional update needs expert_occupancy");
  Eigen::MatrixXd log_ratio(mdp.num_states, mdp.num_actions);
  for (int s = 0; s < mdp.num_states; ++s) {
    for (int a = 0; a < mdp.num_actions; ++a) {
      const double pe = mdp.expert_occupancy(s, a), pa = e.occupancy(s, a);
      if (!(pe > 0.0) || !(pa > 0.0)) {
        throw Error("functional update: log(rho_E / rho_pi) is undefined at " + StateAction(s, a) +
                    " (rho_E = " + std::to_string(pe) + ", rho_pi = " + std::to_string(pa) +
                    "); it needs both occupancies positive");
      }
      log_ratio(s, a) = std::log(pe) - std::log(pa);
    }
  }
  return e.theta - mdp.beta * ProjectOntoFeatures(mdp, log_ratio);
}

bool GeometryReport::converged() const {
  if (method == GeometryMethod::kDense) return true;
  return hbar_lanczos.converged() && preconditioned_lanczos.converged() &&
         change_lanczos.converged();
}

namespace {

// H = sum_q w_q Psi^T (diag(rho_q) - rho_q rho_q^T) Psi by its products (the e-geodesic's
// occupancies rho_q at the nodes), and its Jacobi preconditioner.
struct IntegralFimProducts {
  const tabular::TabularMdp& mdp;
  Quadrature q;
  std::vector<Eigen::MatrixXd> rhos;
  IntegralFimProducts(const tabular::TabularMdp& m, const Eigen::Ref<const Eigen::MatrixXd>& from,
                      const Eigen::Ref<const Eigen::MatrixXd>& to, int order)
      : mdp(m), q(GaussLegendre(order)), rhos(GeodesicOccupancies(from, to, q)) {}
  Eigen::VectorXd operator()(const Eigen::VectorXd& v) const {
    const Eigen::MatrixXd x = RewardsOf(mdp, v);  // Psi v
    Eigen::MatrixXd out = Eigen::MatrixXd::Zero(x.rows(), x.cols());
    for (std::size_t k = 0; k < rhos.size(); ++k) {
      const Eigen::MatrixXd& rho = rhos[k];
      const double mean = (rho.array() * x.array()).sum();
      out.array() += q.weights(static_cast<Eigen::Index>(k)) * rho.array() * (x.array() - mean);
    }
    return FeatureExpectation(mdp, out);
  }
  // The preconditioner: for one-hot features the diagonal part D = sum_q w_q diag(rho_q) of
  // H = D - sum_q w_q rho_q rho_q^T (D^{-1} H is the identity plus rank q: CG ends in ~q + 1
  // iterations); for general features H's own diagonal.
  Eigen::VectorXd Preconditioner() const {
    Eigen::VectorXd diag = Eigen::VectorXd::Zero(mdp.feature_dim());
    for (std::size_t k = 0; k < rhos.size(); ++k) {
      Eigen::VectorXd dk = FeatureDiagonal(mdp, rhos[k]);
      if (!mdp.one_hot_features()) dk -= FeatureExpectation(mdp, rhos[k]).cwiseAbs2();
      diag += q.weights(static_cast<Eigen::Index>(k)) * dk;
    }
    return diag;
  }
};

// The eigenvalues of the lanczos path: Hbar's and the pencil (Hbar, H)'s extremes; `change`
// (set here) gives lambda_max(H_{i+1}) x = lambda H_i x at the next iterate's evaluation.
void LanczosEigenvalues(const tabular::TabularMdp& mdp, const DualEvaluation& e,
                        const Eigen::Ref<const Eigen::VectorXd>& theta,
                        const Eigen::Ref<const Eigen::VectorXd>& theta_star,
                        const GeometryOptions& options, GeometryReport& r,
                        std::function<double(const DualEvaluation&)>& change) {
  const Eigen::Index d = mdp.feature_dim();
  const Eigen::MatrixXd null = NullDirections(mdp);
  r.subspace_dimension = static_cast<int>(d - null.cols());
  if (r.subspace_dimension == 0)
    throw Error("geometry: the features leave no identifiable direction");
  const int order = options.quadrature_order;
  // One evaluation per node of Hbar's quadrature, warm-started along the segment, kept for the
  // products (with its own factorization unless factorization-free).
  const Quadrature q = GaussLegendre(order);
  const tabular::OccupancyOptions& occupancy = options.dual.occupancy;
  const bool iterative = occupancy.method == tabular::OccupancyMethod::kAnderson;
  auto nodes = std::make_shared<std::vector<DualEvaluation>>();
  auto solvers = std::make_shared<std::vector<std::unique_ptr<tabular::OccupancySolver>>>();
  Eigen::VectorXd warm, warm_occupancy;
  for (Eigen::Index k = 0; k < q.nodes.size(); ++k) {
    const Eigen::VectorXd theta_k = theta_star + q.nodes(k) * (theta - theta_star);
    if (!iterative) solvers->push_back(std::make_unique<tabular::OccupancySolver>(mdp));
    nodes->push_back(EvaluateDual(mdp, theta_k, options.dual, warm.size() ? &warm : nullptr,
                                  iterative ? nullptr : solvers->back().get(),
                                  warm_occupancy.size() ? &warm_occupancy : nullptr));
    warm = nodes->back().values.v;
    if (iterative) warm_occupancy = nodes->back().state_occupancy;
  }
  const VectorOperator hbar = [&mdp, &options, &r, q, nodes, solvers,
                               iterative](const Eigen::VectorXd& v) {
    Eigen::VectorXd out = Eigen::VectorXd::Zero(v.size());
    for (std::size_t k = 0; k < nodes->size(); ++k) {
      const DualEvaluation& ek = (*nodes)[k];
      out += q.weights(static_cast<Eigen::Index>(k)) *
             (iterative ? DualHessianProductIterative(
                              mdp, ek, v, options.product_tolerance,
                              options.dual.occupancy.anderson_depth,
                              options.dual.occupancy.max_iterations, &r.product_sweeps)
                        : DualHessianProduct(mdp, ek, *(*solvers)[k], v));
      ++r.hessian_products;
    }
    return out;
  };
  auto fim = std::make_shared<IntegralFimProducts>(mdp, e.target_occupancy, e.occupancy, order);
  const Eigen::VectorXd fim_diagonal = fim->Preconditioner();
  const VectorOperator h = [fim](const Eigen::VectorXd& v) { return (*fim)(v); };
  const VectorOperator solve_h = [h, fim_diagonal, null, &options, &r](const Eigen::VectorXd& b) {
    const double target = options.cg_tolerance * ProjectOut(null, b).norm();
    const PcgResult cg = PreconditionedConjugateGradient(h, fim_diagonal, b, target,
                                                         options.max_cg_iterations, null);
    r.cg_iterations += cg.products;
    if (cg.residual_norm > target) {
      throw Error("geometry: the H^-1 solve by conjugate gradients stopped at residual " +
                  std::to_string(cg.residual_norm) + " > " + std::to_string(target) +
                  (cg.breakdown ? " (H not positive definite on U)"
                                : " (max_cg_iterations = " +
                                      std::to_string(options.max_cg_iterations) + " used up)"));
    }
    return cg.x;
  };
  r.hbar_lanczos = LanczosExtremeEigenvalues(hbar, d, null, options.lanczos);
  r.preconditioned_lanczos =
      LanczosExtremeEigenvalues(hbar, d, null, options.lanczos, h, solve_h);
  // The nodes' evaluations and factorizations are not needed past here.
  nodes->clear();
  solvers->clear();
  const double tol = options.lanczos.tolerance;
  r.hbar_eigenvalues = r.hbar_lanczos.ConvergedValues(tol);
  r.preconditioned_eigenvalues = r.preconditioned_lanczos.ConvergedValues(tol);
  change = [&mdp, &options, &r, d, null, h, solve_h, order](const DualEvaluation& next) {
    const IntegralFimProducts fim_next(mdp, next.target_occupancy, next.occupancy, order);
    r.change_lanczos = LanczosExtremeEigenvalues(
        [&fim_next](const Eigen::VectorXd& v) { return fim_next(v); }, d, null, options.lanczos,
        h, solve_h);
    return r.change_lanczos.lambda_max();
  };
}

}  // namespace

GeometryReport AnalyzeGeometry(const tabular::TabularMdp& mdp,
                               const Eigen::Ref<const Eigen::VectorXd>& theta,
                               const Eigen::Ref<const Eigen::VectorXd>& theta_star,
                               const GeometryOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("geometry: " + why);
  if (mdp.expert_occupancy.size() == 0) throw Error("geometry needs expert_occupancy");
  const auto start = std::chrono::steady_clock::now();
  const bool iterative = options.dual.occupancy.method == tabular::OccupancyMethod::kAnderson;
  const DualEvaluation e = EvaluateDual(mdp, theta, options.dual);
  const int order = options.quadrature_order;
  GeometryReport r;
  r.method = options.method;
  r.dual = e.dual;
  // lambda_max(H_{i+1} x = lambda H_i x) at the next iterate's evaluation.
  std::function<double(const DualEvaluation&)> change;
  if (options.method == GeometryMethod::kLanczos) {
    LanczosEigenvalues(mdp, e, theta, theta_star, options, r, change);
  } else {
    const Eigen::MatrixXd h = IntegralFim(mdp, e.target_occupancy, e.occupancy, order);
    const Eigen::MatrixXd hbar = IntegralHessian(mdp, theta_star, theta, order, options.dual);
    const Eigen::MatrixXd u = IdentifiableSubspace(mdp);
    if (u.cols() == 0) throw Error("geometry: the features leave no identifiable direction");
    r.subspace_dimension = static_cast<int>(u.cols());
    r.hbar_eigenvalues = SubspaceEigenvalues(hbar, u);
    r.preconditioned_eigenvalues = GeneralizedSubspaceEigenvalues(hbar, h, u);
    change = [&mdp, h, u, order](const DualEvaluation& next) {
      const Eigen::MatrixXd h_next =
          IntegralFim(mdp, next.target_occupancy, next.occupancy, order);
      const Eigen::VectorXd ev = GeneralizedSubspaceEigenvalues(h_next, h, u);
      return ev(ev.size() - 1);
    };
  }
  auto kappa = [](const Eigen::VectorXd& ev) { return ev(ev.size() - 1) / ev(0); };
  auto contraction = [](double k) { return (k - 1.0) / (k + 1.0); };
  const Eigen::VectorXd& eh = r.hbar_eigenvalues;
  const Eigen::VectorXd& ep = r.preconditioned_eigenvalues;
  r.kappa_hbar = kappa(eh);
  r.kappa_preconditioned = kappa(ep);
  r.contraction_hbar = contraction(r.kappa_hbar);
  r.contraction_preconditioned = contraction(r.kappa_preconditioned);
  r.alpha_star = 2.0 / (eh(0) + eh(eh.size() - 1));
  r.epsilon_star = 2.0 / (mdp.beta * (ep(0) + ep(ep.size() - 1)));
  // Corollary C.3: the next functional iterate and the norm change to its integral FIM.
  r.next_theta = theta - r.epsilon_star * FunctionalDirection(mdp, e);
  r.next_theta_vanilla = theta - r.alpha_star * e.gradient;
  const DualEvaluation next = EvaluateDual(mdp, r.next_theta, options.dual, &e.values.v, nullptr,
                                           iterative ? &e.state_occupancy : nullptr);
  r.changing_norm_factor = std::sqrt(change(next));
  r.functional_contraction = r.changing_norm_factor * r.contraction_preconditioned;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

}  // namespace rkhs::irl
