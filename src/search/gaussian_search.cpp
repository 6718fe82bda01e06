// REPS and MORE updates of a Gaussian search distribution; see the header for the maths.
#include "rkhs/search/gaussian_search.hpp"

#include <nlopt.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"

namespace rkhs::search {
namespace {

std::string Num(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

Eigen::LLT<Eigen::MatrixXd> Cholesky(const Eigen::MatrixXd& s, const char* what) {
  Eigen::LLT<Eigen::MatrixXd> llt(s);
  if (llt.info() != Eigen::Success)
    throw Error(std::string(what) + ": covariance is not positive definite");
  return llt;
}

double LogDet(const Eigen::LLT<Eigen::MatrixXd>& llt) {
  return 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
}

std::string NloptResultName(nlopt::result r) {
  switch (r) {
    case nlopt::SUCCESS:
      return "success";
    case nlopt::STOPVAL_REACHED:
      return "stopval-reached";
    case nlopt::FTOL_REACHED:
      return "ftol-reached";
    case nlopt::XTOL_REACHED:
      return "xtol-reached";
    case nlopt::MAXEVAL_REACHED:
      return "maxeval-reached";
    case nlopt::MAXTIME_REACHED:
      return "maxtime-reached";
    default:
      return "failure";
  }
}

// Runs `opt` from x, mapping NLopt's exceptions to a status: a round-off-limited stop still
// leaves the best point found in x (NLopt's contract), which is what REPS/MORE use.
std::string RunNlopt(nlopt::opt& opt, std::vector<double>& x, double& value) {
  try {
    return NloptResultName(opt.optimize(x, value));
  } catch (const nlopt::roundoff_limited&) {
    return "roundoff-limited";
  } catch (const std::exception& e) {
    throw Error(std::string("NLopt failed: ") + e.what());
  }
}

void CheckReturns(const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon) {
  if (returns.size() < 2)
    throw Error("returns: need at least 2 samples, got " + std::to_string(returns.size()));
  if (!returns.allFinite()) throw Error("returns: not finite");
  if (!(epsilon > 0.0) || !std::isfinite(epsilon))
    throw Error("epsilon = " + Num(epsilon) + ": must be finite and > 0");
}

// The max-shifted scaled dual of u (<= 0, max 0): g(eta) and g'(eta).
struct ScaledReps {
  const Eigen::VectorXd* u;
  double epsilon;
  int evaluations = 0;
};

double ScaledRepsDual(const Eigen::VectorXd& u, double epsilon, double eta, double* grad) {
  const Eigen::ArrayXd e = (u.array() / eta).exp();
  const double mean_e = e.mean();
  const double log_mean = std::log(mean_e);
  if (grad != nullptr) {
    const double weighted_u = (e * u.array()).sum() / e.sum();
    *grad = epsilon + log_mean - weighted_u / eta;
  }
  return eta * epsilon + eta * log_mean;
}

double RepsObjective(unsigned /*n*/, const double* x, double* grad, void* data) {
  auto* d = static_cast<ScaledReps*>(data);
  ++d->evaluations;
  double g = 0.0;
  const double v = ScaledRepsDual(*d->u, d->epsilon, x[0], grad ? &g : nullptr);
  if (grad) grad[0] = g;
  return v;
}

double WeightsKl(const Eigen::VectorXd& w) {
  const double n = static_cast<double>(w.size());
  double kl = 0.0;
  for (double wi : w)
    if (wi > 0.0) kl += wi * std::log(wi * n);
  return kl;
}

}  // namespace

double KlDivergence(const Gaussian& p, const Gaussian& q) {
  if (p.dim() != q.dim() || p.covariance.rows() != p.dim() || q.covariance.rows() != q.dim())
    throw Error("KlDivergence: dimensions differ (" + std::to_string(p.dim()) + " vs " +
                std::to_string(q.dim()) + ")");
  const auto lp = Cholesky(p.covariance, "KlDivergence p");
  const auto lq = Cholesky(q.covariance, "KlDivergence q");
  const Eigen::MatrixXd qinv_p = lq.solve(p.covariance);
  const Eigen::VectorXd diff = q.mean - p.mean;
  const double maha = diff.dot(lq.solve(diff));
  return 0.5 * (qinv_p.trace() + maha - p.dim() + LogDet(lq) - LogDet(lp));
}

double Entropy(const Gaussian& g) {
  const auto l = Cholesky(g.covariance, "Entropy");
  return 0.5 * (g.dim() * (kLog2Pi + 1.0) + LogDet(l));
}

double RepsDualValue(const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon, double eta) {
  CheckReturns(returns, epsilon);
  if (!(eta > 0.0)) throw Error("eta = " + Num(eta) + ": must be > 0");
  const double rmax = returns.maxCoeff();
  const Eigen::VectorXd u = returns.array() - rmax;
  return rmax + ScaledRepsDual(u, epsilon, eta, nullptr);
}

Eigen::VectorXd RepsWeights(const Eigen::Ref<const Eigen::VectorXd>& returns, double eta) {
  if (!(eta > 0.0)) throw Error("eta = " + Num(eta) + ": must be > 0");
  Eigen::VectorXd w = ((returns.array() - returns.maxCoeff()) / eta).exp();
  return w / w.sum();
}

RepsDual SolveRepsDual(const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon) {
  CheckReturns(returns, epsilon);
  RepsDual out;
  const double rmax = returns.maxCoeff(), range = rmax - returns.minCoeff();
  if (!(range > 0.0)) {  // all returns equal: any eta, uniform weights
    out.eta = std::numeric_limits<double>::infinity();
    out.dual = rmax;
    out.status = "constant-returns";
    return out;
  }
  const Eigen::VectorXd u = (returns.array() - rmax) / range;  // in [-1, 0]
  ScaledReps data{&u, epsilon};
  // The scaled temperature lives in [1e-9, 1e9]: below 1e-9 the weights are a point mass on the
  // best sample up to exp(-1e-9 gap) (double precision), above it they are uniform.
  constexpr double kLow = 1e-9, kHigh = 1e9;
  nlopt::opt opt(nlopt::LD_MMA, 1);
  opt.set_lower_bounds(std::vector<double>{kLow});
  opt.set_upper_bounds(std::vector<double>{kHigh});
  opt.set_min_objective(RepsObjective, &data);
  opt.set_xtol_rel(1e-12);
  opt.set_ftol_rel(1e-15);
  opt.set_maxeval(2000);
  std::vector<double> x{1.0};
  double value = 0.0;
  out.status = RunNlopt(opt, x, value);
  const double eta_scaled = x[0];
  out.eta = eta_scaled * range;
  out.dual = rmax + range * ScaledRepsDual(u, epsilon, eta_scaled, nullptr);
  out.weights_kl = WeightsKl(RepsWeights(returns, out.eta));
  out.evaluations = data.evaluations;
  out.at_lower_bound = eta_scaled <= kLow * (1.0 + 1e-6);
  return out;
}

RepsStep RepsUpdate(const Gaussian& current, const Eigen::Ref<const Eigen::MatrixXd>& samples,
                    const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon,
                    double min_variance) {
  if (samples.rows() != current.dim() || samples.cols() != returns.size())
    throw Error("RepsUpdate: samples are " + std::to_string(samples.rows()) + " x " +
                std::to_string(samples.cols()) + ", expected " + std::to_string(current.dim()) +
                " x " + std::to_string(returns.size()));
  if (!(min_variance >= 0.0)) throw Error("min_variance = " + Num(min_variance) + ": must be >= 0");
  RepsStep step;
  step.dual = SolveRepsDual(returns, epsilon);
  const Eigen::VectorXd w = std::isfinite(step.dual.eta)
                                ? RepsWeights(returns, step.dual.eta)
                                : Eigen::VectorXd::Constant(returns.size(), 1.0 / returns.size());
  step.next.mean = samples * w;
  const Eigen::MatrixXd centered = samples.colwise() - step.next.mean;
  step.next.covariance = centered * w.asDiagonal() * centered.transpose();
  step.next.covariance = 0.5 * (step.next.covariance + step.next.covariance.transpose());
  step.next.covariance.diagonal().array() += min_variance;
  if (Eigen::LLT<Eigen::MatrixXd>(step.next.covariance).info() != Eigen::Success) {
    step.collapsed = true;
    step.kl = step.entropy_loss = std::numeric_limits<double>::quiet_NaN();
    return step;
  }
  step.kl = KlDivergence(step.next, current);
  step.entropy_loss = Entropy(current) - Entropy(step.next);
  return step;
}

double QuadraticModel::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  return z.dot(a * z) + b.dot(z) + c;
}

QuadraticModel FitQuadraticModel(const Eigen::Ref<const Eigen::MatrixXd>& z,
                                 const Eigen::Ref<const Eigen::VectorXd>& y, double ridge) {
  const int d = static_cast<int>(z.rows());
  const Eigen::Index n = z.cols();
  if (y.size() != n)
    throw Error("FitQuadraticModel: " + std::to_string(n) + " samples but " +
                std::to_string(y.size()) + " targets");
  if (!(ridge >= 0.0) || !std::isfinite(ridge))
    throw Error("ridge = " + Num(ridge) + ": must be finite and >= 0");
  const int f = d + d * (d + 1) / 2;  // features without the intercept
  Eigen::MatrixXd x(n, f);
  for (Eigen::Index i = 0; i < n; ++i) {
    int k = 0;
    for (int p = 0; p < d; ++p) x(i, k++) = z(p, i);
    for (int p = 0; p < d; ++p)
      for (int q = p; q < d; ++q) x(i, k++) = z(p, i) * z(q, i);
  }
  const Eigen::RowVectorXd x_mean = x.colwise().mean();
  const double y_mean = y.mean();
  x.rowwise() -= x_mean;
  const Eigen::VectorXd yc = y.array() - y_mean;
  Eigen::VectorXd w;
  const double nd = static_cast<double>(n);
  if (f <= n) {
    Eigen::MatrixXd g = x.transpose() * x / nd;
    g.diagonal().array() += ridge;
    Eigen::LDLT<Eigen::MatrixXd> ldlt(g);
    if (ldlt.info() != Eigen::Success || ldlt.rcond() < 1e-14)
      throw Error("FitQuadraticModel: singular normal equations (raise ridge = " + Num(ridge) +
                  ")");
    w = ldlt.solve(x.transpose() * yc / nd);
  } else {
    Eigen::MatrixXd k = x * x.transpose();
    k.diagonal().array() += nd * ridge;
    Eigen::LLT<Eigen::MatrixXd> llt(k);
    if (llt.info() != Eigen::Success)
      throw Error("FitQuadraticModel: singular kernel system (raise ridge = " + Num(ridge) + ")");
    w = x.transpose() * llt.solve(yc);
  }
  QuadraticModel m;
  m.b = w.head(d);
  m.a = Eigen::MatrixXd::Zero(d, d);
  int k = d;
  for (int p = 0; p < d; ++p)
    for (int q = p; q < d; ++q, ++k) {
      if (p == q) {
        m.a(p, p) = w(k);
      } else {
        m.a(p, q) = m.a(q, p) = 0.5 * w(k);
      }
    }
  m.c = y_mean - x_mean.dot(w);
  return m;
}

namespace {

// The model's eigen-decomposition, shared by every dual evaluation.
struct MoreProblem {
  Eigen::VectorXd a_eig;  // eigenvalues of A
  Eigen::MatrixXd v;      // eigenvectors
  Eigen::VectorXd b_rot;  // V^T b (the plain problem; empty for a contextual one)
  Eigen::VectorXd b2;     // diag(V^T E[b b^T] V): (V^T b)^2, or its average over contexts
  double c = 0.0;
  double epsilon = 0.0, floor = 0.0;
  bool with_entropy = true;
  int evaluations = 0;
};

MoreProblem DecomposeA(const Eigen::MatrixXd& a) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (a + a.transpose()));
  if (es.info() != Eigen::Success) throw Error("MORE: eigen-decomposition of the model failed");
  MoreProblem p;
  p.a_eig = es.eigenvalues();
  p.v = es.eigenvectors();
  return p;
}

MoreProblem Decompose(const QuadraticModel& model, double epsilon, double floor) {
  MoreProblem p = DecomposeA(model.a);
  p.b_rot = p.v.transpose() * model.b;
  p.b2 = p.b_rot.array().square();
  p.c = model.c;
  p.epsilon = epsilon;
  p.floor = floor;
  p.with_entropy = std::isfinite(floor);
  return p;
}

MoreProblem DecomposeContextual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b_moment, double c,
                                double epsilon, double floor) {
  if (a.rows() != a.cols() || b_moment.rows() != a.rows() || b_moment.cols() != a.rows())
    throw Error("contextual MORE: A is " + std::to_string(a.rows()) + " x " +
                std::to_string(a.cols()) + ", E[b b^T] " + std::to_string(b_moment.rows()) + " x " +
                std::to_string(b_moment.cols()));
  MoreProblem p = DecomposeA(a);
  p.b2 = (p.v.transpose() * (0.5 * (b_moment + b_moment.transpose())) * p.v).diagonal();
  p.b2 = p.b2.cwiseMax(0.0);  // a second moment: round-off below zero is zero
  p.c = c;
  p.epsilon = epsilon;
  p.floor = floor;
  p.with_entropy = std::isfinite(floor);
  return p;
}

double DualOf(const MoreProblem& p, double eta, double omega, double* d_eta, double* d_omega) {
  const int d = static_cast<int>(p.a_eig.size());
  const Eigen::ArrayXd m = eta - 2.0 * p.a_eig.array();
  if ((m <= 0.0).any()) {
    if (d_eta) *d_eta = -1.0;
    if (d_omega) *d_omega = 0.0;
    return std::numeric_limits<double>::infinity();
  }
  const double s = eta + omega;
  const double log_det_m = m.log().sum();
  const Eigen::ArrayXd b2 = p.b2.array();
  double g = eta * p.epsilon + p.c - 0.5 * s * (log_det_m - d * std::log(s)) + 0.5 * (b2 / m).sum();
  if (p.with_entropy) g += -omega * p.floor + 0.5 * omega * d * kLog2Pi;
  // KL(pi || N(0, I)) and H(pi) with pi = N(M^-1 b, s M^-1).
  const double log_det_sigma = d * std::log(s) - log_det_m;
  const double kl = 0.5 * (s * (1.0 / m).sum() + (b2 / m.square()).sum() - d - log_det_sigma);
  const double h = 0.5 * (d * (kLog2Pi + 1.0) + log_det_sigma);
  if (d_eta) *d_eta = p.epsilon - kl;
  if (d_omega) *d_omega = p.with_entropy ? h - p.floor : 0.0;
  return g;
}

double MoreObjective(unsigned n, const double* x, double* grad, void* data) {
  auto* p = static_cast<MoreProblem*>(data);
  ++p->evaluations;
  double ge = 0.0, go = 0.0;
  const double v = DualOf(*p, x[0], n > 1 ? x[1] : 0.0, &ge, &go);
  if (grad) {
    grad[0] = ge;
    if (n > 1) grad[1] = go;
  }
  return v;
}

}  // namespace

double MoreDualValue(const QuadraticModel& model, double epsilon, double entropy_floor, double eta,
                     double omega, double* d_eta, double* d_omega) {
  const MoreProblem p = Decompose(model, epsilon, entropy_floor);
  return DualOf(p, eta, omega, d_eta, d_omega);
}

namespace {

// Minimizes the dual of problem p (NLopt LD_MMA over eta > max(0, 2 lambda_max(A)), omega >= 0);
// fills everything of MoreDual but next.mean.
MoreDual MinimizeDual(MoreProblem& p, double epsilon, double entropy_floor) {
  const int d = static_cast<int>(p.a_eig.size());
  // eta I - 2A must stay positive definite: the dual is +inf beyond, and -> +inf at the edge.
  const double edge = std::max(0.0, 2.0 * p.a_eig.maxCoeff());
  const double eta_low = edge + 1e-9 * (1.0 + edge);
  const unsigned n = p.with_entropy ? 2 : 1;
  nlopt::opt opt(nlopt::LD_MMA, n);
  std::vector<double> low{eta_low}, high{1e12};
  if (n == 2) {
    low.push_back(0.0);
    high.push_back(1e12);
  }
  opt.set_lower_bounds(low);
  opt.set_upper_bounds(high);
  opt.set_min_objective(MoreObjective, &p);
  opt.set_xtol_rel(1e-10);
  opt.set_ftol_rel(1e-14);
  opt.set_maxeval(5000);
  std::vector<double> x{std::max(2.0 * edge, edge + 1.0)};
  if (n == 2) x.push_back(1.0);
  double value = 0.0;
  MoreDual out;
  out.status = RunNlopt(opt, x, value);
  out.eta = x[0];
  out.omega = n == 2 ? x[1] : 0.0;
  out.evaluations = p.evaluations;
  double ge = 0.0, go = 0.0;
  out.dual = DualOf(p, out.eta, out.omega, &ge, &go);
  if (!std::isfinite(out.dual)) throw Error("MORE: the dual is not finite at its minimizer");
  out.kl = epsilon - ge;
  out.entropy = p.with_entropy ? go + entropy_floor : 0.0;
  const Eigen::ArrayXd m = out.eta - 2.0 * p.a_eig.array();
  const double s = out.eta + out.omega;
  out.next.covariance = p.v * (s / m).matrix().asDiagonal() * p.v.transpose();
  if (!p.with_entropy)
    out.entropy = 0.5 * (d * (kLog2Pi + 1.0) + (d * std::log(s) - m.log().sum()));
  return out;
}

void CheckDualBounds(double epsilon, double entropy_floor) {
  if (!(epsilon > 0.0) || !std::isfinite(epsilon))
    throw Error("epsilon = " + Num(epsilon) + ": must be finite and > 0");
  if (std::isnan(entropy_floor)) throw Error("entropy floor is NaN");
}

}  // namespace

MoreDual SolveMoreDual(const QuadraticModel& model, double epsilon, double entropy_floor) {
  CheckDualBounds(epsilon, entropy_floor);
  MoreProblem p = Decompose(model, epsilon, entropy_floor);
  MoreDual out = MinimizeDual(p, epsilon, entropy_floor);
  const Eigen::ArrayXd m = out.eta - 2.0 * p.a_eig.array();
  out.next.mean = p.v * (p.b_rot.array() / m).matrix();
  return out;
}

double ContextualMoreDualValue(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b_moment, double c,
                               double epsilon, double entropy_floor, double eta, double omega,
                               double* d_eta, double* d_omega) {
  const MoreProblem p = DecomposeContextual(a, b_moment, c, epsilon, entropy_floor);
  return DualOf(p, eta, omega, d_eta, d_omega);
}

MoreDual SolveContextualMoreDual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b_moment,
                                 double c, double epsilon, double entropy_floor) {
  CheckDualBounds(epsilon, entropy_floor);
  MoreProblem p = DecomposeContextual(a, b_moment, c, epsilon, entropy_floor);
  MoreDual out = MinimizeDual(p, epsilon, entropy_floor);
  out.next.mean.resize(0);
  return out;
}

MoreStep MoreUpdate(const Gaussian& current, const Eigen::Ref<const Eigen::MatrixXd>& samples,
                    const Eigen::Ref<const Eigen::VectorXd>& returns, double epsilon,
                    double entropy_loss_bound, double ridge) {
  const int d = current.dim();
  if (samples.rows() != d || samples.cols() != returns.size())
    throw Error("MoreUpdate: samples are " + std::to_string(samples.rows()) + " x " +
                std::to_string(samples.cols()) + ", expected " + std::to_string(d) + " x " +
                std::to_string(returns.size()));
  if (!returns.allFinite()) throw Error("returns: not finite");
  if (std::isnan(entropy_loss_bound)) throw Error("entropy_loss_bound is NaN");
  const auto llt = Cholesky(current.covariance, "MoreUpdate current");
  const Eigen::MatrixXd l = llt.matrixL();
  const Eigen::MatrixXd z =
      l.triangularView<Eigen::Lower>().solve(samples.colwise() - current.mean);
  // Standardized targets keep the dual's eta of order one whatever the returns' units.
  const double mean = returns.mean();
  double sd = std::sqrt((returns.array() - mean).square().mean());
  if (!(sd > 0.0)) sd = 1.0;
  const Eigen::VectorXd y = (returns.array() - mean) / sd;
  const QuadraticModel model = FitQuadraticModel(z, y, ridge);
  const double h_white = 0.5 * d * (kLog2Pi + 1.0);  // H(N(0, I))
  MoreStep step;
  step.dual =
      SolveMoreDual(model, epsilon,
                    std::isfinite(entropy_loss_bound) ? h_white - entropy_loss_bound
                                                      : -std::numeric_limits<double>::infinity());
  double ss_res = 0.0, ss_tot = y.squaredNorm();
  for (Eigen::Index i = 0; i < z.cols(); ++i)
    ss_res += std::pow(y(i) - model.Evaluate(z.col(i)), 2);
  step.model_r2 = ss_tot > 0.0 ? 1.0 - ss_res / ss_tot : 0.0;
  step.next.mean = current.mean + l * step.dual.next.mean;
  step.next.covariance = l * step.dual.next.covariance * l.transpose();
  step.next.covariance = 0.5 * (step.next.covariance + step.next.covariance.transpose());
  step.kl = KlDivergence(step.next, current);
  step.entropy_loss = Entropy(current) - Entropy(step.next);
  return step;
}

}  // namespace rkhs::search
