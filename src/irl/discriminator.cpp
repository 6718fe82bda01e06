// Kernel logistic-regression discriminator: Nystrom features, Newton fit, held-out L2.
#include "rkhs/irl/discriminator.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>

#include "logistic.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::irl {
namespace {

using internal::Sigmoid;
using internal::Softplus;

// c_i = 1 / (2 n_class(i)) over the rows with these labels.
Eigen::VectorXd ClassWeights(const Eigen::Ref<const Eigen::VectorXd>& y) {
  const double n1 = y.sum(), n0 = static_cast<double>(y.size()) - n1;
  if (n1 < 1 || n0 < 1)
    throw Error("discriminator: both classes need samples (expert " + std::to_string(n1) +
                ", agent " + std::to_string(n0) + ")");
  Eigen::VectorXd c(y.size());
  for (Eigen::Index i = 0; i < y.size(); ++i) c(i) = y(i) > 0.5 ? 0.5 / n1 : 0.5 / n0;
  return c;
}

Eigen::VectorXd Margins(const Eigen::Ref<const Eigen::MatrixXd>& X,
                        const Eigen::Ref<const Eigen::VectorXd>& offset,
                        const Eigen::Ref<const Eigen::VectorXd>& theta) {
  Eigen::VectorXd z = X * theta;
  if (offset.size() > 0) z += offset;
  return z;
}

// One sample's loss at margin z and its first two derivatives in z (the file comment of the
// header: the logistic loss, or -g_f(z) for an expert and f*(g_f(z)) for an agent sample).
struct LossTerms {
  double value, d1, d2;
};
LossTerms SampleLoss(const std::optional<FDivergence>& f, bool expert, double z) {
  constexpr double kLog2 = 0.69314718055994530942;
  if (!f) {
    const double s = expert ? 1.0 : -1.0, p = Sigmoid(z);
    return {Softplus(-s * z), p - (expert ? 1.0 : 0.0), p * (1.0 - p)};
  }
  switch (*f) {
    case FDivergence::kForwardKl: {
      if (expert) return {-z, -1.0, 0.0};
      const double e = std::exp(z - 1.0);
      return {e, e, e};
    }
    case FDivergence::kReverseKl: {
      if (!expert) return {z - 1.0, 1.0, 0.0};
      const double e = std::exp(-z);
      return {e, -e, e};
    }
    case FDivergence::kJensenShannon: {
      const double p = Sigmoid(z);
      return expert ? LossTerms{Softplus(-z) - kLog2, p - 1.0, p * (1.0 - p)}
                    : LossTerms{Softplus(z) - kLog2, p, p * (1.0 - p)};
    }
    case FDivergence::kSquaredHellinger: {
      const double e = std::exp(expert ? -z : z);
      return {e - 1.0, expert ? -e : e, e};
    }
    case FDivergence::kPearson:
      return expert ? LossTerms{-z, -1.0, 0.0} : LossTerms{0.25 * z * z + z, 0.5 * z + 1.0, 0.5};
  }
  return {0.0, 0.0, 0.0};
}

// Class-weighted mean log-loss and balanced accuracy of logits z (for an f-divergence, of the
// log-ratios FLogRatio(z)).
void Score(const Eigen::VectorXd& margins, const Eigen::Ref<const Eigen::VectorXd>& y, double* loss,
           double* accuracy, const std::optional<FDivergence>& divergence = std::nullopt) {
  const Eigen::VectorXd c = ClassWeights(y);
  Eigen::VectorXd z = margins;
  if (divergence)
    for (Eigen::Index i = 0; i < z.size(); ++i) z(i) = FLogRatio(*divergence, z(i));
  double l = 0.0, acc = 0.0;
  for (Eigen::Index i = 0; i < z.size(); ++i) {
    const double s = y(i) > 0.5 ? 1.0 : -1.0;
    l += c(i) * Softplus(-s * z(i));
    acc += c(i) * ((s * z(i) > 0) ? 1.0 : 0.0);
  }
  if (loss) *loss = l;
  if (accuracy) *accuracy = acc;
}

Eigen::MatrixXd Rows(const Eigen::Ref<const Eigen::MatrixXd>& X,
                     const std::vector<Eigen::Index>& idx) {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(idx.size()), X.cols());
  for (std::size_t i = 0; i < idx.size(); ++i)
    out.row(static_cast<Eigen::Index>(i)) = X.row(idx[i]);
  return out;
}
Eigen::VectorXd Entries(const Eigen::Ref<const Eigen::VectorXd>& v,
                        const std::vector<Eigen::Index>& idx) {
  Eigen::VectorXd out(static_cast<Eigen::Index>(idx.size()));
  if (v.size() == 0) return Eigen::VectorXd();
  for (std::size_t i = 0; i < idx.size(); ++i) out(static_cast<Eigen::Index>(i)) = v(idx[i]);
  return out;
}

}  // namespace

// ---- f-divergences (the header's table) ----
double FGenerator(FDivergence f, double u) {
  const auto xlogx = [](double x) { return x > 0.0 ? x * std::log(x) : 0.0; };
  switch (f) {
    case FDivergence::kForwardKl:
      return xlogx(u);
    case FDivergence::kReverseKl:
      return -std::log(u);
    case FDivergence::kJensenShannon:
      return xlogx(u) - (u + 1.0) * std::log((u + 1.0) / 2.0);
    case FDivergence::kSquaredHellinger:
      return (std::sqrt(u) - 1.0) * (std::sqrt(u) - 1.0);
    case FDivergence::kPearson:
      return (u - 1.0) * (u - 1.0);
  }
  return 0.0;
}

double FConjugate(FDivergence f, double t) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  switch (f) {
    case FDivergence::kForwardKl:
      return std::exp(t - 1.0);
    case FDivergence::kReverseKl:
      return t < 0.0 ? -1.0 - std::log(-t) : kInf;
    case FDivergence::kJensenShannon:
      return t < std::log(2.0) ? -std::log(2.0 - std::exp(t)) : kInf;
    case FDivergence::kSquaredHellinger:
      return t < 1.0 ? t / (1.0 - t) : kInf;
    case FDivergence::kPearson:
      return 0.25 * t * t + t;
  }
  return kInf;
}

double FActivation(FDivergence f, double v) {
  switch (f) {
    case FDivergence::kForwardKl:
    case FDivergence::kPearson:
      return v;
    case FDivergence::kReverseKl:
      return -std::exp(-v);
    case FDivergence::kJensenShannon:
      return std::log(2.0) - Softplus(-v);
    case FDivergence::kSquaredHellinger:
      return 1.0 - std::exp(-v);
  }
  return v;
}

double FConjugateOfActivation(FDivergence f, double v) {
  return SampleLoss(f, /*expert=*/false, v).value;
}

double FOptimalV(FDivergence f, double log_u) {
  switch (f) {
    case FDivergence::kForwardKl:
      return 1.0 + log_u;
    case FDivergence::kReverseKl:
    case FDivergence::kJensenShannon:
      return log_u;
    case FDivergence::kSquaredHellinger:
      return 0.5 * log_u;
    case FDivergence::kPearson:
      return 2.0 * std::expm1(log_u);
  }
  return log_u;
}

double FLogRatio(FDivergence f, double v) {
  switch (f) {
    case FDivergence::kForwardKl:
      return v - 1.0;
    case FDivergence::kReverseKl:
    case FDivergence::kJensenShannon:
      return v;
    case FDivergence::kSquaredHellinger:
      return 2.0 * v;
    case FDivergence::kPearson:
      // u = 1 + v / 2 must be positive; below, the ratio is taken as 1e-300 (log -690.8).
      return std::log(std::max(1.0 + 0.5 * v, 1e-300));
  }
  return v;
}

std::vector<Eigen::Index> SampleRows(Eigen::Index n, Eigen::Index count, std::uint64_t seed) {
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(n));
  std::iota(idx.begin(), idx.end(), Eigen::Index{0});
  const Eigen::Index m = std::min(n, count);
  std::mt19937_64 rng(seed);
  for (Eigen::Index j = 0; j < m; ++j) {
    const auto r = std::min<Eigen::Index>(
        n - 1, j + static_cast<Eigen::Index>(base::Uniform01(rng) * static_cast<double>(n - j)));
    std::swap(idx[static_cast<std::size_t>(j)], idx[static_cast<std::size_t>(r)]);
  }
  idx.resize(static_cast<std::size_t>(m));
  return idx;
}

// ---- features ----
NystromFeatureMap::NystromFeatureMap(kernels::StateActionKernel kernel,
                                     kernels::Standardizer standardizer,
                                     const Eigen::Ref<const Eigen::MatrixXd>& landmark_states,
                                     const Eigen::Ref<const Eigen::VectorXi>& landmark_actions)
    : kernel_(std::move(kernel)), standardizer_(std::move(standardizer)) {
  const Eigen::Index m = landmark_states.rows();
  if (m < 1 || landmark_actions.size() != m)
    throw Error("NystromFeatureMap: " + std::to_string(m) + " landmark states and " +
                std::to_string(landmark_actions.size()) + " actions (need >= 1, equal)");
  centers_ = standardizer_.Apply(landmark_states);
  actions_ = landmark_actions;
  Eigen::MatrixXd K(m, m);
  kernel_.Gram(centers_, actions_, centers_, actions_, K);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(K);
  if (eig.info() != Eigen::Success) throw Error("NystromFeatureMap: eigensolver failed");
  const Eigen::VectorXd& lam = eig.eigenvalues();
  const double cut = 1e-10 * std::max(lam.maxCoeff(), 0.0);
  std::vector<Eigen::Index> keep;
  for (Eigen::Index j = 0; j < m; ++j)
    if (lam(j) > cut && lam(j) > 0) keep.push_back(j);
  if (keep.empty()) throw Error("NystromFeatureMap: the landmark Gram matrix is zero");
  projection_.resize(m, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t c = 0; c < keep.size(); ++c)
    projection_.col(static_cast<Eigen::Index>(c)) =
        eig.eigenvectors().col(keep[c]) / std::sqrt(lam(keep[c]));
}

Eigen::MatrixXd NystromFeatureMap::Map(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                       const Eigen::Ref<const Eigen::VectorXi>& actions) const {
  Eigen::MatrixXd G(states.rows(), centers_.rows());
  kernel_.Gram(standardizer_.Apply(states), actions, centers_, actions_, G);
  return G * projection_;
}

kernels::KernelExpansion NystromFeatureMap::Expansion(
    const Eigen::Ref<const Eigen::VectorXd>& w) const {
  if (w.size() != dim())
    throw Error("NystromFeatureMap::Expansion: " + std::to_string(w.size()) + " weights for " +
                std::to_string(dim()) + " features");
  kernels::KernelExpansion e;
  e.kernel = kernel_;
  e.standardizer = standardizer_;
  e.centers = centers_;
  e.center_actions = actions_;
  e.coefficients = projection_ * w;
  return e;
}

// ---- logistic regression and f-MAX's objectives ----
double ClassObjective(const ClassProblem& problem, const Eigen::Ref<const Eigen::VectorXd>& theta,
                      Eigen::VectorXd* gradient, Eigen::MatrixXd* hessian) {
  const auto& [X, y, offset, l2, divergence] = problem;
  const Eigen::VectorXd c = ClassWeights(y);
  const Eigen::VectorXd z = Margins(X, offset, theta);
  double J = 0.5 * (l2.array() * theta.array().square()).sum();
  Eigen::VectorXd r(z.size()), curv(z.size());
  if (!divergence) {
    // The logistic loss written out (as before the f-divergences were added: the same
    // floating-point operations, so logistic fits are bit-identical to the earlier results).
    for (Eigen::Index i = 0; i < z.size(); ++i) {
      const double s = y(i) > 0.5 ? 1.0 : -1.0;
      J += c(i) * Softplus(-s * z(i));
      const double p = Sigmoid(z(i));
      r(i) = c(i) * (p - y(i));        // d/dz of c log(1 + exp(-s z))
      curv(i) = c(i) * p * (1.0 - p);  // d2/dz2
    }
  } else {
    for (Eigen::Index i = 0; i < z.size(); ++i) {
      const LossTerms t = SampleLoss(divergence, y(i) > 0.5, z(i));
      J += c(i) * t.value;
      r(i) = c(i) * t.d1;     // d/dz
      curv(i) = c(i) * t.d2;  // d2/dz2 (>= 0: every loss is convex in z)
    }
  }
  if (gradient) *gradient = X.transpose() * r + (l2.array() * theta.array()).matrix();
  if (hessian) {
    // X^T diag(curv) X as one symmetric rank-n update (a GEMM-speed SYRK).
    const Eigen::MatrixXd Xw = curv.cwiseSqrt().asDiagonal() * X;
    hessian->setZero(X.cols(), X.cols());
    hessian->selfadjointView<Eigen::Lower>().rankUpdate(Xw.transpose());
    *hessian = hessian->selfadjointView<Eigen::Lower>();
    hessian->diagonal() += l2;
  }
  return J;
}

void MinimizeNewton(const NewtonObjective& f, Eigen::VectorXd* theta, double tolerance,
                    int max_iterations, int halvings, bool require_sufficient_decrease,
                    int* iterations, bool* converged, double* gradient_norm) {
  Eigen::VectorXd g;
  Eigen::MatrixXd H;
  double J = f(*theta, &g, &H);
  int it = 0;
  bool ok = g.lpNorm<Eigen::Infinity>() <= tolerance;
  while (!ok && it < max_iterations) {
    // The unpenalized bias makes H singular only for a degenerate design; a tiny ridge keeps the
    // Cholesky defined without moving the optimum noticeably.
    H.diagonal().array() += 1e-12;
    Eigen::LLT<Eigen::MatrixXd> llt(H);
    if (llt.info() != Eigen::Success) break;
    const Eigen::VectorXd dir = -llt.solve(g);
    const double slope = g.dot(dir);
    double t = 1.0, Jn = 0.0;
    bool armijo = false;
    Eigen::VectorXd next;
    for (int ls = 0; ls < halvings; ++ls, t *= 0.5) {
      next = *theta + t * dir;
      Jn = f(next, nullptr, nullptr);
      if (std::isfinite(Jn) && Jn <= J + 1e-4 * t * slope) {
        armijo = true;
        break;
      }
    }
    ++it;
    // No sufficient decrease: the decrease is below the objective's round-off (the
    // floating-point optimum). Stop, or (the logistic fits' rule) go on while J does not grow.
    if (require_sufficient_decrease ? !armijo : !(Jn <= J)) break;
    *theta = next;
    J = f(*theta, &g, &H);
    ok = g.lpNorm<Eigen::Infinity>() <= tolerance;
  }
  if (iterations) *iterations = it;
  if (converged) *converged = ok;
  if (gradient_norm) *gradient_norm = g.lpNorm<Eigen::Infinity>();
}

Eigen::VectorXd FitClassObjective(const ClassProblem& problem, double tolerance, int max_iterations,
                                  int* iterations, bool* converged, double* gradient_norm) {
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(problem.X.cols());
  MinimizeNewton([&](const Eigen::VectorXd& t, Eigen::VectorXd* g,
                     Eigen::MatrixXd* H) { return ClassObjective(problem, t, g, H); },
                 &theta, tolerance, max_iterations, /*halvings=*/60,
                 /*require_sufficient_decrease=*/false, iterations, converged, gradient_norm);
  return theta;
}

const base::OptionSchema<DiscriminatorOptions>& DiscriminatorOptions::Schema() {
  using O = DiscriminatorOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("landmarks", &O::landmarks, "Nystrom landmarks, half from each sample set",
               base::InRange(2, 100'000))
          .Add("l2_min", &O::l2_min, "smallest L2 of the held-out grid", base::FiniteAbove(0.0))
          .Add("l2_max", &O::l2_max, "largest L2 of the held-out grid", base::FiniteAbove(0.0))
          .Add("l2_points", &O::l2_points, "log-spaced L2 values tried", base::InRange(1, 100))
          .Add("holdout_fraction", &O::holdout_fraction, "fraction of each class held out",
               base::InOpen(0.0, 1.0))
          .Add("tolerance", &O::tolerance, "Newton: |grad J|_inf tolerance", base::FiniteAbove(0.0))
          .Add("max_iterations", &O::max_iterations, "Newton: steps per fit",
               base::InRange(1, 10'000));
  return schema;
}

bool DiscriminatorOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  if (l2_max < l2_min) {
    if (why) *why = "l2_max = " + base::FormatReal(l2_max) + ": must be >= l2_min";
    return false;
  }
  return true;
}

std::string DiscriminatorReport::BriefReport() const {
  char b[240];
  std::snprintf(b, sizeof b,
                "discriminator: l2 %.3g, %d Newton steps (%s, |grad| %.2g), log-loss %.4f "
                "(held-out %.4f), balanced accuracy %.3f, %.3f s",
                l2, iterations, converged ? "converged" : "not converged", gradient_norm, log_loss,
                heldout, accuracy, seconds);
  return b;
}

Eigen::VectorXd FitDiscriminator(const Eigen::Ref<const Eigen::MatrixXd>& X,
                                 const Eigen::Ref<const Eigen::VectorXd>& y,
                                 const Eigen::Ref<const Eigen::VectorXd>& offset,
                                 const DiscriminatorOptions& options, std::uint64_t seed,
                                 DiscriminatorReport* report,
                                 const std::optional<FDivergence>& divergence) {
  std::string why;
  if (!options.IsValid(&why)) throw Error("discriminator." + why);
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::Index n = X.rows(), p = X.cols();
  if (y.size() != n || (offset.size() != 0 && offset.size() != n))
    throw Error("FitDiscriminator: mismatched rows");
  // Held-out split: a fraction of each class.
  std::vector<Eigen::Index> cls[2];
  for (Eigen::Index i = 0; i < n; ++i) cls[y(i) > 0.5 ? 1 : 0].push_back(i);
  std::vector<Eigen::Index> train, held;
  for (int c = 0; c < 2; ++c) {
    const auto nc = static_cast<Eigen::Index>(cls[c].size());
    const auto nh =
        static_cast<Eigen::Index>(std::floor(options.holdout_fraction * static_cast<double>(nc)));
    const std::vector<Eigen::Index> order =
        SampleRows(nc, nc, base::SplitMix64(seed + static_cast<std::uint64_t>(c)));
    for (Eigen::Index j = 0; j < nc; ++j)
      (j < nh ? held : train)
          .push_back(cls[c][static_cast<std::size_t>(order[static_cast<std::size_t>(j)])]);
  }
  DiscriminatorReport rep;
  auto penalty = [&](double l2) {
    Eigen::VectorXd v = Eigen::VectorXd::Constant(p, l2);
    v(p - 1) = 0.0;  // the bias
    return v;
  };
  const bool can_hold_out = [&] {
    double h1 = 0, t1 = 0;
    for (auto i : held) h1 += y(i);
    for (auto i : train) t1 += y(i);
    return h1 >= 1 && h1 < static_cast<double>(held.size()) && t1 >= 1 &&
           t1 < static_cast<double>(train.size());
  }();
  double best = std::numeric_limits<double>::infinity();
  rep.l2 = options.l2_max;
  for (int k = 0; k < options.l2_points; ++k) {
    const double l2 =
        options.l2_points == 1
            ? options.l2_min
            : options.l2_min * std::pow(options.l2_max / options.l2_min,
                                        static_cast<double>(k) / (options.l2_points - 1));
    rep.l2_grid.push_back(l2);
    if (!can_hold_out || options.l2_points == 1) {
      rep.heldout_log_loss.push_back(std::nan(""));
      continue;
    }
    const Eigen::MatrixXd Xt = Rows(X, train);
    const Eigen::VectorXd yt = Entries(y, train), ot = Entries(offset, train);
    const Eigen::VectorXd th =
        FitClassObjective({Xt, yt, ot, penalty(l2), divergence}, options.tolerance,
                          options.max_iterations, nullptr, nullptr, nullptr);
    // The held-out objective without the penalty (the log-loss for the logistic loss).
    double loss = 0.0;
    if (divergence)
      loss = ClassObjective({Rows(X, held), Entries(y, held), Entries(offset, held),
                             Eigen::VectorXd::Zero(p), divergence},
                            th, nullptr, nullptr);
    else
      Score(Margins(Rows(X, held), Entries(offset, held), th), Entries(y, held), &loss, nullptr);
    rep.heldout_log_loss.push_back(loss);
    if (loss < best) {
      best = loss;
      rep.l2 = l2;
    }
  }
  if (options.l2_points == 1) rep.l2 = options.l2_min;
  rep.heldout = best;
  const Eigen::VectorXd theta = FitClassObjective(
      {X, y, offset, penalty(rep.l2), divergence}, options.tolerance, options.max_iterations,
      &rep.iterations, &rep.converged, &rep.gradient_norm);
  Score(Margins(X, offset, theta), y, &rep.log_loss, &rep.accuracy, divergence);
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (report) *report = rep;
  return theta;
}

// ---- state-action discriminator ----
KernelDiscriminator KernelDiscriminator::Fit(
    const kernels::StateActionKernel& kernel, const kernels::Standardizer& standardizer,
    const Eigen::Ref<const Eigen::MatrixXd>& expert_states,
    const Eigen::Ref<const Eigen::VectorXi>& expert_actions,
    const Eigen::Ref<const Eigen::MatrixXd>& agent_states,
    const Eigen::Ref<const Eigen::VectorXi>& agent_actions, const DiscriminatorOptions& options,
    std::uint64_t seed, const std::optional<FDivergence>& divergence,
    const NystromFeatureMap* fixed_map, const Eigen::VectorXd* prior) {
  const Eigen::Index ne = expert_states.rows(), na = agent_states.rows();
  if (ne < 2 || na < 2 || expert_actions.size() != ne || agent_actions.size() != na ||
      expert_states.cols() != agent_states.cols())
    throw Error("KernelDiscriminator: expert " + std::to_string(ne) + " x " +
                std::to_string(expert_states.cols()) + " and agent " + std::to_string(na) + " x " +
                std::to_string(agent_states.cols()) +
                " samples (need >= 2 each, one dimension, one action per state)");
  const Eigen::Index d = expert_states.cols();
  Eigen::MatrixXd S(ne + na, d);
  S << expert_states, agent_states;
  Eigen::VectorXi A(ne + na);
  A << expert_actions, agent_actions;
  Eigen::VectorXd y(ne + na);
  y << Eigen::VectorXd::Ones(ne), Eigen::VectorXd::Zero(na);

  KernelDiscriminator out;
  if (fixed_map) {
    out.map_ = *fixed_map;
  } else {
    const std::uint64_t lseed = base::StreamSeed(seed, base::Stream::kDiscriminator, 0);
    const Eigen::Index half = options.landmarks / 2;
    std::vector<Eigen::Index> li = SampleRows(ne, half, lseed);
    for (Eigen::Index j : SampleRows(na, options.landmarks - half, base::SplitMix64(lseed)))
      li.push_back(ne + j);
    out.map_ = NystromFeatureMap(kernel, standardizer, Rows(S, li), A(li));
  }
  const NystromFeatureMap& map = out.map_;
  Eigen::MatrixXd X(ne + na, map.dim() + 1);
  X.leftCols(map.dim()) = map.Map(S, A);
  X.col(map.dim()).setOnes();

  Eigen::VectorXd offset;
  if (prior) {
    if (!fixed_map || prior->size() != X.cols())
      throw Error("KernelDiscriminator: a prior of " + std::to_string(prior->size()) +
                  " weights needs the fixed features it was fitted on (" +
                  std::to_string(X.cols()) + " weights here)");
    offset = X * *prior;
  }
  Eigen::VectorXd theta = FitDiscriminator(X, y, offset, options,
                                           base::StreamSeed(seed, base::Stream::kDiscriminator, 1),
                                           &out.report_, divergence);
  if (prior) theta += *prior;
  out.expansion_ = map.Expansion(theta.head(map.dim()));
  out.bias_ = theta(map.dim());
  out.theta_ = std::move(theta);
  return out;
}

Eigen::VectorXd KernelDiscriminator::Logit(const Eigen::Ref<const Eigen::MatrixXd>& states,
                                           const Eigen::Ref<const Eigen::VectorXi>& actions) const {
  return (expansion_.Evaluate(states, actions).array() + bias_).matrix();
}

}  // namespace rkhs::irl
