// Continuous inverse RL: learned rewards from a kernel discriminator and the IRL loop on RKHS-PPO.
#include "rkhs/irl/continuous_irl.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <utility>

#include "logistic.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::irl {
namespace {

using internal::Sigmoid;
using internal::Softplus;

// Terms of a functional-update expansion below this weight (relative to the largest
// coefficient) are dropped: (1 - eps)^k decays geometrically and they no longer matter.
constexpr double kDropWeight = 1e-12;

kernels::KernelExpansion Concatenate(const kernels::KernelExpansion& a, double wa,
                                     const kernels::KernelExpansion& b, double wb) {
  if (a.size() == 0) {
    kernels::KernelExpansion out = b;
    out.coefficients *= wb;
    return out;
  }
  if (a.centers.rows() == b.centers.rows() && a.centers.cols() == b.centers.cols() &&
      a.centers == b.centers && a.center_actions == b.center_actions) {
    // The same centres (fixed_landmarks): one expansion with the coefficients combined.
    kernels::KernelExpansion out = a;
    out.coefficients = wa * a.coefficients + wb * b.coefficients;
    return out;
  }
  kernels::KernelExpansion out = a;
  const Eigen::Index na = a.size(), nb = b.size();
  out.centers.resize(na + nb, a.centers.cols());
  out.centers << a.centers, b.centers;
  out.center_actions.resize(na + nb);
  out.center_actions << a.center_actions, b.center_actions;
  out.coefficients.resize(na + nb);
  out.coefficients << wa * a.coefficients, wb * b.coefficients;
  // Drop negligible terms.
  const double cut = kDropWeight * out.coefficients.cwiseAbs().maxCoeff();
  std::vector<Eigen::Index> keep;
  for (Eigen::Index j = 0; j < na + nb; ++j)
    if (std::abs(out.coefficients(j)) > cut) keep.push_back(j);
  if (static_cast<Eigen::Index>(keep.size()) < na + nb) {
    out.centers = Eigen::MatrixXd(out.centers(keep, Eigen::all));
    out.center_actions = Eigen::VectorXi(out.center_actions(keep));
    out.coefficients = Eigen::VectorXd(out.coefficients(keep));
  }
  return out;
}

// Gauss-Hermite nodes x_k and weights w_k / sqrt(pi) for E_{e ~ N(0,1)}[g(e)] ~= sum_k w_k
// g(sqrt(2) x_k), by Golub-Welsch (the eigenvalues of the Jacobi matrix of the Hermite
// polynomials).
struct GaussHermite {
  Eigen::VectorXd nodes, weights;
  explicit GaussHermite(int n) {
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(n, n);
    for (int k = 1; k < n; ++k) J(k, k - 1) = J(k - 1, k) = std::sqrt(k / 2.0);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(J);
    nodes = std::sqrt(2.0) * eig.eigenvalues();
    weights = eig.eigenvectors().row(0).transpose().array().square();  // sums to 1
  }
};
const GaussHermite& Hermite16() {
  static const GaussHermite gh(16);
  return gh;
}

// VAIRL's design: AIRL's X = [psi, gamma (1 - done) psi' - psi, 1], the state features at s and s',
// labels, offsets -log pi.
struct VairlDesign {
  const Eigen::MatrixXd& X;
  const Eigen::MatrixXd& psi;
  const Eigen::MatrixXd& psi_next;
  const Eigen::VectorXd& done;
  const Eigen::VectorXd& y;
  const Eigen::VectorXd& offset;
  double gamma;
};

// The Lagrangian of VAIRL at fixed beta and sigma (continuous_irl.hpp's comment), with its
// gradient and Hessian in theta = [a_g, a_h, b]; *kl gets the mixture-mean KL.
double VairlObjective(const VairlDesign& d, const Eigen::VectorXd& c, double beta, double sigma,
                      double l2, const Eigen::VectorXd& theta, Eigen::VectorXd* gradient,
                      Eigen::MatrixXd* hessian, double* kl, double* loss) {
  const Eigen::Index n = d.X.rows(), p = d.psi.cols();
  const Eigen::VectorXd m = d.X * theta + d.offset;
  const Eigen::VectorXd mu_g = d.psi * theta.head(p), mu_h = d.psi * theta.segment(p, p),
                        mu_hn = d.psi_next * theta.segment(p, p);
  const double kl_sigma = GaussianKlToPrior(0.0, sigma);
  double J = 0.5 * l2 * theta.head(2 * p).squaredNorm(), L = 0.0, K = 0.0;
  Eigen::VectorXd r(n), curv(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double nd = 1.0 - d.done(i);
    const double s = sigma * std::sqrt(2.0 + d.gamma * d.gamma * nd);
    double d1 = 0.0, d2 = 0.0;
    L += c(i) * ExpectedLogLoss(m(i), s, d.y(i) > 0.5, &d1, &d2);
    r(i) = c(i) * d1;
    curv(i) = c(i) * d2;
    K += c(i) * (0.5 * (mu_g(i) * mu_g(i) + mu_h(i) * mu_h(i) + nd * mu_hn(i) * mu_hn(i)) +
                 (2.0 + nd) * kl_sigma);
  }
  J += L + beta * K;
  if (kl) *kl = K;
  if (loss) *loss = L;
  if (gradient) {
    Eigen::VectorXd g = d.X.transpose() * r;
    g.head(2 * p) += l2 * theta.head(2 * p);
    const Eigen::VectorXd nd = (1.0 - d.done.array()).matrix();
    g.head(p) += beta * (d.psi.transpose() * c.cwiseProduct(mu_g));
    g.segment(p, p) += beta * (d.psi.transpose() * c.cwiseProduct(mu_h) +
                               d.psi_next.transpose() * c.cwiseProduct(nd).cwiseProduct(mu_hn));
    *gradient = g;
  }
  if (hessian) {
    // X^T diag(curv) X as one symmetric rank-n update (as the logistic fit builds it).
    const Eigen::MatrixXd Xw = curv.cwiseSqrt().asDiagonal() * d.X;
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(d.X.cols(), d.X.cols());
    H.selfadjointView<Eigen::Lower>().rankUpdate(Xw.transpose());
    H = H.selfadjointView<Eigen::Lower>();
    H.diagonal().head(2 * p).array() += l2;
    if (beta > 0.0) {
      const Eigen::MatrixXd Pw = c.cwiseSqrt().asDiagonal() * d.psi;
      const Eigen::MatrixXd PPw =
          c.cwiseProduct((1.0 - d.done.array()).matrix()).cwiseSqrt().asDiagonal() * d.psi_next;
      const Eigen::MatrixXd G = Pw.transpose() * Pw;
      H.block(0, 0, p, p) += beta * G;
      H.block(p, p, p, p) += beta * (G + PPw.transpose() * PPw);
    }
    *hessian = H;
  }
  return J;
}

// Newton on VairlObjective from theta (in place), stopping where the line search finds no
// sufficient decrease (VAIRL's fits run inside a search over sigma; crawling there is costly).
void VairlNewton(const VairlDesign& d, const Eigen::VectorXd& c, double beta, double sigma,
                 double l2, double tolerance, int max_iterations, Eigen::VectorXd* theta,
                 int* iterations, bool* converged, double* gradient_norm) {
  MinimizeNewton(
      [&](const Eigen::VectorXd& t, Eigen::VectorXd* g, Eigen::MatrixXd* H) {
        return VairlObjective(d, c, beta, sigma, l2, t, g, H, nullptr, nullptr);
      },
      theta, tolerance, max_iterations, /*halvings=*/30, /*require_sufficient_decrease=*/true,
      iterations, converged, gradient_norm);
}

// VAIRL's discriminator (continuous_irl.hpp): sigma by golden section on log sigma in [1e-3, 3]
// (the inner Newton warm-started from the previous point), then one dual step on beta.
Eigen::VectorXd FitVairl(const VairlDesign& d, const ContinuousIrlOptions& o, double beta,
                         DiscriminatorReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::Index n = d.X.rows();
  Eigen::VectorXd c(n);
  const double n1 = d.y.sum(), n0 = static_cast<double>(n) - n1;
  if (n1 < 1 || n0 < 1) throw Error("irl: vairl needs expert and agent samples");
  for (Eigen::Index i = 0; i < n; ++i) c(i) = d.y(i) > 0.5 ? 0.5 / n1 : 0.5 / n0;
  const double l2 = o.discriminator.l2_min, tol = o.discriminator.tolerance;
  const int max_it = o.discriminator.max_iterations;
  Eigen::VectorXd theta = Eigen::VectorXd::Zero(d.X.cols());
  // The search's inner fits stop at a looser tolerance (1e-6: the objective is then within
  // ~1e-12 of its minimum, far below the differences the search compares); the final fit at
  // the configured one.
  auto value = [&](double log_sigma) {
    VairlNewton(d, c, beta, std::exp(log_sigma), l2, std::max(tol, 1e-6), max_it, &theta, nullptr,
                nullptr, nullptr);
    return VairlObjective(d, c, beta, std::exp(log_sigma), l2, theta, nullptr, nullptr, nullptr,
                          nullptr);
  };
  // Golden section: 10 steps shrink the bracket of width log(3000) = 8.0 to 8.0 * 0.618^10 ~
  // 0.065 in log sigma (sigma to 7%; each step is a Newton fit, the fit's dominant cost).
  constexpr double kPhi = 0.61803398874989485;
  double lo = std::log(1e-3), hi = std::log(3.0);
  double x1 = hi - kPhi * (hi - lo), x2 = lo + kPhi * (hi - lo);
  double f1 = value(x1), f2 = value(x2);
  for (int k = 0; k < 10; ++k) {
    if (f1 <= f2) {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - kPhi * (hi - lo);
      f1 = value(x1);
    } else {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + kPhi * (hi - lo);
      f2 = value(x2);
    }
  }
  const double sigma = std::exp(0.5 * (lo + hi));
  DiscriminatorReport rep;
  VairlNewton(d, c, beta, sigma, l2, tol, max_it, &theta, &rep.iterations, &rep.converged,
              &rep.gradient_norm);
  double kl = 0.0, loss = 0.0;
  VairlObjective(d, c, beta, sigma, l2, theta, nullptr, nullptr, &kl, &loss);
  rep.l2 = l2;
  rep.l2_grid = {l2};
  rep.heldout_log_loss = {std::nan("")};
  rep.heldout = std::nan("");
  rep.log_loss = loss;  // the expected log-loss under the encoders' noise
  const Eigen::VectorXd m = d.X * theta + d.offset;
  double acc = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) acc += c(i) * (((d.y(i) > 0.5) == (m(i) > 0)) ? 1.0 : 0.0);
  rep.accuracy = acc;
  rep.bottleneck_beta = beta;
  rep.bottleneck_kl = kl;
  rep.encoder_sigma = sigma;
  rep.bottleneck_beta_next = std::max(0.0, beta + o.vairl_beta_step * (kl - o.vairl_ic));
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (report) *report = rep;
  return theta;
}

Eigen::Index Terminals(const base::Transitions& t) {
  return static_cast<Eigen::Index>((t.done.array() > 0.5).count());
}

}  // namespace

double GailReward(double h, GailForm form) {
  // log sigmoid(h) = -softplus(-h); -log(1 - sigmoid(h)) = softplus(h).
  return form == GailForm::kLogD ? -Softplus(-h) : Softplus(h);
}

double FairlReward(double h) { return std::exp(h) * (-h); }

double ExpectedLogLoss(double m, double s, bool expert, double* d1, double* d2) {
  const GaussHermite& gh = Hermite16();
  const double y = expert ? 1.0 : -1.0;
  double v = 0.0, g = 0.0, h = 0.0;
  for (Eigen::Index k = 0; k < gh.nodes.size(); ++k) {
    const double z = m + s * gh.nodes(k), w = gh.weights(k), p = Sigmoid(z);
    v += w * Softplus(-y * z);
    g += w * (p - (expert ? 1.0 : 0.0));
    h += w * p * (1.0 - p);
  }
  if (d1) *d1 = g;
  if (d2) *d2 = h;
  return v;
}

double FmaxReward(FDivergence divergence, double v) {
  // Where the agent has no samples the fitted v of the divergences whose expert loss is linear
  // (forward-kl, pearson) grows until the ridge stops it; measured on CartPole, forward-kl's
  // exp(v) overflowed in 3 of 5 runs. v is capped at kMaxOutput (a density ratio above ~e^49),
  // where every reward is increasing or, for FAIRL's, already -5e22: the cap changes no reward
  // the fit can tell apart and keeps the batch's standardization finite.
  constexpr double kMaxOutput = 50.0;
  v = std::min(v, kMaxOutput);
  if (divergence == FDivergence::kForwardKl) return FairlReward(FLogRatio(divergence, v));
  return FConjugateOfActivation(divergence, v);
}

double AbsorbingLogRatio(Eigen::Index expert_terminals, Eigen::Index expert_samples,
                         Eigen::Index agent_terminals, Eigen::Index agent_samples) {
  return std::log((static_cast<double>(expert_terminals) + 0.5) /
                  (static_cast<double>(expert_samples) + 1.0)) -
         std::log((static_cast<double>(agent_terminals) + 0.5) /
                  (static_cast<double>(agent_samples) + 1.0));
}

const base::OptionSchema<ContinuousIrlOptions>& ContinuousIrlOptions::Schema() {
  using O = ContinuousIrlOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("irl.update", &O::update, "the reward update (docs/design.md §6)")
          .Add("irl.step", &O::step, "functional: eps of r <- (1 - eps) r + eps beta h",
               base::All(base::Above(0.0), base::InRange(0.0, 1.0)))
          .Add("irl.beta", &O::beta, "functional: beta (the reward's scale)",
               base::FiniteAbove(0.0))
          .Add("irl.gail_form", &O::gail_form, "gail: log D or -log(1 - D)")
          .Add("irl.step_power", &O::step_power,
               "functional: eps_j = step j^-p at IRL iteration j (0: constant)",
               base::FiniteAtLeast(0.0))
          .Add("irl.freeze_accuracy", &O::freeze_accuracy,
               "keep the reward when the discriminator's balanced accuracy is <= this (0: never)",
               base::InHalfOpen(0.0, 1.0))
          .Add("irl.airl_reward", &O::airl_reward,
               "airl: log-ratio (log D - log(1 - D) = f - log pi, the seed's) or shaping (f)")
          .Add("irl.f_divergence", &O::f_divergence,
               "f-max: the f-divergence of the discriminator's objective and the reward")
          .Add("irl.gcl_segment", &O::gcl_segment,
               "gan-gcl: steps per trajectory segment (0 = whole episodes)",
               base::InRange(0, 10'000'000))
          .Add("irl.vairl_ic", &O::vairl_ic,
               "vairl: the information bound I_c [nats per sample] of the bottleneck",
               base::FiniteAbove(0.0))
          .Add("irl.vairl_beta", &O::vairl_beta, "vairl: the dual variable beta at the first fit",
               base::FiniteAtLeast(0.0))
          .Add("irl.vairl_beta_step", &O::vairl_beta_step,
               "vairl: the dual step size of beta <- max(0, beta + step (KL - I_c)); 0 = fixed",
               base::FiniteAtLeast(0.0))
          .Add("irl.ppo_iterations", &O::ppo_iterations, "RKHS-PPO iterations per IRL iteration",
               base::InRange(1, 100'000))
          .Add("irl.max_expert_samples", &O::max_expert_samples,
               "expert samples per discriminator fit (redrawn each IRL iteration)",
               base::InRange(2, 10'000'000))
          .Add("irl.absorbing", &O::absorbing,
               "terminations lead to an absorbing state whose reward the update learns")
          .Add("irl.absorbing_floor", &O::absorbing_floor,
               "if the expert terminates less often: r_abs <= the smallest reward on the batch")
          .Add("irl.fixed_landmarks", &O::fixed_landmarks,
               "every discriminator fit reuses the first fit's landmarks (the reward keeps m "
               "centres)")
          .Add("irl.warm_start", &O::warm_start,
               "centre each discriminator fit's ridge at the previous fit's weights (needs "
               "irl.fixed_landmarks; functional, gail, fairl, f-max)")
          .Add("irl.normalize", &O::normalize,
               "standardize the learned reward on each batch (absorbing reward included)")
          .Nest("discriminator", &O::discriminator, DiscriminatorOptions::Schema());
  return schema;
}

bool ContinuousIrlOptions::IsValid(std::string* why) const {
  if (!Schema().Validate(*this, why)) return false;
  if (warm_start && !fixed_landmarks) {
    if (why) *why = "irl.warm_start = true: needs irl.fixed_landmarks = true (the same features)";
    return false;
  }
  if (warm_start && (update == ContinuousUpdate::kAirl || update == ContinuousUpdate::kVairl ||
                     update == ContinuousUpdate::kGanGcl)) {
    if (why)
      *why = "irl.warm_start = true: only with the state-action discriminator (functional, gail, "
             "fairl, f-max), not irl.update = " +
             std::string(base::EnumName(update));
    return false;
  }
  std::string d;
  if (!discriminator.IsValid(&d)) {
    if (why) *why = "discriminator." + d;
    return false;
  }
  return true;
}

// ---- learned reward ----
Eigen::VectorXd LearnedReward::StateRewards(const base::Transitions& batch,
                                            const Eigen::VectorXd* log_pi) const {
  const Eigen::Index n = batch.size();
  if (needs_log_pi() && (log_pi == nullptr || log_pi->size() != n)) {
    throw Error(
        "irl: the airl reward log D - log(1 - D) (airl_reward = log-ratio) needs log pi(a|s) of "
        "the " +
        std::to_string(n) + " transitions" +
        (log_pi ? " (got " + std::to_string(log_pi->size()) + ")" : std::string()));
  }
  Eigen::VectorXd r = Eigen::VectorXd::Zero(n);
  if (!set_) return r;
  if (is_airl()) {
    const Eigen::VectorXi zeros = Eigen::VectorXi::Zero(n);
    const Eigen::VectorXd g = f_.Evaluate(batch.states, zeros);
    const Eigen::VectorXd phi_s = phi_.Evaluate(batch.states, zeros);
    const Eigen::VectorXd phi_n = phi_.Evaluate(batch.next_states, zeros);
    for (Eigen::Index i = 0; i < n; ++i) {
      r(i) = needs_log_pi() ? AirlLogRatioReward(g(i) + bias_, phi_s(i), phi_n(i), batch.done(i),
                                                 gamma_, (*log_pi)(i))
                            : AirlReward(g(i) + bias_, phi_s(i), phi_n(i), batch.done(i), gamma_);
    }
  } else {
    const Eigen::VectorXd h = (f_.Evaluate(batch.states, batch.actions).array() + bias_).matrix();
    for (Eigen::Index i = 0; i < n; ++i) {
      switch (update_) {
        case ContinuousUpdate::kGail:
          r(i) = GailReward(h(i), form_);
          break;
        case ContinuousUpdate::kFairl:
          r(i) = FairlReward(h(i));
          break;
        case ContinuousUpdate::kFmax:
          r(i) = FmaxReward(divergence_, h(i));
          break;
        case ContinuousUpdate::kGanGcl:
          r(i) = h(i) - (*log_pi)(i);
          break;
        default:
          r(i) = h(i);
          break;
      }
    }
  }
  return r;
}

Eigen::VectorXd LearnedReward::Evaluate(const base::Transitions& batch, bool normalize,
                                        const Eigen::VectorXd* log_pi) const {
  Eigen::VectorXd r = StateRewards(batch, log_pi);
  double r_abs = r_abs_;
  if (normalize && set_ && r.size() > 1) {
    const double mean = r.mean();
    const double sd = std::sqrt((r.array() - mean).square().mean());
    const double scale = sd > 1e-12 ? sd : 1.0;
    r = ((r.array() - mean) / scale).matrix();
    r_abs = (r_abs - mean) / scale;
  }
  if (absorbing_)
    for (Eigen::Index i = 0; i < r.size(); ++i)
      if (batch.done(i) > 0.5) r(i) += gamma_ * r_abs / (1.0 - gamma_);
  return r;
}

void LearnedReward::UpdateFromLogit(const kernels::KernelExpansion& h, double h_bias,
                                    double h_absorbing, double eps, double beta) {
  switch (update_) {
    case ContinuousUpdate::kFunctional:
      f_ = Concatenate(f_, 1.0 - eps, h, eps * beta);
      bias_ = (1.0 - eps) * bias_ + eps * beta * h_bias;
      r_abs_ = (1.0 - eps) * r_abs_ + eps * beta * h_absorbing;
      break;
    case ContinuousUpdate::kGail:
      f_ = h;
      bias_ = h_bias;
      r_abs_ = GailReward(h_absorbing, form_);
      break;
    case ContinuousUpdate::kFairl:
      f_ = h;
      bias_ = h_bias;
      r_abs_ = FairlReward(h_absorbing);
      break;
    case ContinuousUpdate::kFmax:
      f_ = h;
      bias_ = h_bias;
      r_abs_ = FmaxReward(divergence_, FOptimalV(divergence_, h_absorbing));
      break;
    case ContinuousUpdate::kAirl:
    case ContinuousUpdate::kVairl:
      throw Error("LearnedReward: the airl and vairl rewards are set by SetAirl");
    case ContinuousUpdate::kGanGcl:
      throw Error("LearnedReward: the gan-gcl reward is set by SetGanGcl");
  }
  set_ = true;
}

void LearnedReward::SetGanGcl(const kernels::KernelExpansion& r, double h_absorbing) {
  if (update_ != ContinuousUpdate::kGanGcl)
    throw Error("LearnedReward::SetGanGcl: not a gan-gcl reward");
  f_ = r;
  bias_ = 0.0;
  r_abs_ = h_absorbing;
  set_ = true;
}

void LearnedReward::SetAirl(const kernels::KernelExpansion& g, double g_bias,
                            const kernels::KernelExpansion& phi, double h_absorbing) {
  if (!is_airl()) throw Error("LearnedReward::SetAirl: not an airl or vairl reward");
  f_ = g;
  bias_ = g_bias;
  phi_ = phi;
  r_abs_ = h_absorbing;
  set_ = true;
}

double LearnedReward::RkhsNorm() const {
  if (f_.size() == 0) return 0.0;
  return std::sqrt(std::max(0.0, f_.RkhsNormSquared()));
}

// ---- helpers ----
Eigen::VectorXd LogPolicyAt(const policy::SoftmaxPolicy& pi,
                            const Eigen::Ref<const Eigen::MatrixXd>& states,
                            const Eigen::Ref<const Eigen::VectorXi>& actions) {
  const Eigen::MatrixXd lp = rl::LogSoftmax(pi.Logits(states));
  Eigen::VectorXd out(states.rows());
  for (Eigen::Index i = 0; i < states.rows(); ++i) out(i) = lp(i, actions(i));
  return out;
}

std::vector<std::pair<Eigen::Index, Eigen::Index>> TrajectorySegments(const base::Transitions& data,
                                                                      int max_length) {
  std::vector<std::pair<Eigen::Index, Eigen::Index>> out;
  const Eigen::Index n = data.size();
  Eigen::Index begin = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const bool end = i + 1 == n || data.done(i) > 0.5 ||
                     (max_length > 0 && i + 1 - begin >= max_length) ||
                     data.next_states.row(i) != data.states.row(i + 1);
    if (end) {
      out.emplace_back(begin, i + 1);
      begin = i + 1;
    }
  }
  return out;
}

base::Transitions SelectTransitions(const base::Transitions& data,
                                    const std::vector<Eigen::Index>& idx) {
  base::Transitions out;
  out.num_actions = data.num_actions;
  out.states = data.states(idx, Eigen::all);
  out.actions = data.actions(idx);
  out.rewards = data.rewards(idx);
  out.next_states = data.next_states(idx, Eigen::all);
  out.done = data.done(idx);
  if (data.has_next_actions()) out.next_actions = data.next_actions(idx);
  if (data.has_next_action_probs()) out.next_action_probs = data.next_action_probs(idx, Eigen::all);
  return out;
}

// ---- the loop ----
ContinuousIrl::ContinuousIrl(ContinuousIrlOptions options, base::Transitions demos,
                             kernels::KernelParams kernel, double gamma, std::uint64_t seed)
    : options_(std::move(options)),
      demos_(std::move(demos)),
      kernel_(std::move(kernel)),
      gamma_(gamma),
      seed_(seed) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
  if (demos_.size() < 2)
    throw Error("irl: the demonstrations hold " + std::to_string(demos_.size()) +
                " transitions (need >= 2)");
  if (!(gamma_ >= 0.0 && gamma_ < 1.0))
    throw Error("irl: gamma = " + base::FormatReal(gamma_) + ": must be in [0, 1)");
  demos_.Validate();
  standardizer_ = kernels::Standardizer::Fit(demos_.states);
  reward_ = LearnedReward(options_.update, options_.gail_form, gamma_, options_.absorbing,
                          options_.airl_reward, options_.f_divergence);
  vairl_beta_ = options_.vairl_beta;
  step_ = options_.step;
}

void ContinuousIrl::Attach(policy::RkhsPpo& trainer) {
  trainer_ = &trainer;
  trainer.SetRewardFunction([this](int, base::Transitions& batch) {
    // The batch was collected by the trainer's current policy pi_k: its log pi_k(a|s).
    Eigen::VectorXd log_pi;
    if (reward_.needs_log_pi())
      log_pi = LogPolicyAt(trainer_->policy(), batch.states, batch.actions);
    batch.rewards = reward_.Evaluate(batch, options_.normalize, &log_pi);
  });
  trainer.AddCallback(this);
}

DiscriminatorReport ContinuousIrl::Update(const base::Transitions& agent,
                                          const Eigen::VectorXd& agent_log_pi,
                                          const base::Transitions& expert,
                                          const Eigen::VectorXd& expert_log_pi, std::uint64_t seed,
                                          double* h_absorbing) {
  const double h_abs = options_.absorbing ? AbsorbingLogRatio(Terminals(expert), expert.size(),
                                                              Terminals(agent), agent.size())
                                          : 0.0;
  if (h_absorbing) *h_absorbing = h_abs;
  const kernels::Kernel k(kernel_);
  if (options_.update == ContinuousUpdate::kGanGcl)
    return UpdateGanGcl(agent, agent_log_pi, expert, expert_log_pi, seed, h_abs);
  if (options_.update != ContinuousUpdate::kAirl && options_.update != ContinuousUpdate::kVairl) {
    const std::optional<FDivergence> divergence = options_.update == ContinuousUpdate::kFmax
                                                      ? std::optional(options_.f_divergence)
                                                      : std::nullopt;
    const bool warm = options_.warm_start && previous_theta_.size() > 0;
    const KernelDiscriminator D = KernelDiscriminator::Fit(
        kernels::StateActionKernel(k, demos_.num_actions), standardizer_, expert.states,
        expert.actions, agent.states, agent.actions, options_.discriminator, seed, divergence,
        fixed_map_ ? &*fixed_map_ : nullptr, warm ? &previous_theta_ : nullptr);
    if (options_.fixed_landmarks && !fixed_map_) fixed_map_ = D.feature_map();
    if (options_.warm_start) previous_theta_ = D.theta();
    reward_.UpdateFromLogit(D.expansion(), D.bias(), h_abs, step_, options_.beta);
    FloorAbsorbing(agent, h_abs);
    return D.report();
  }
  // AIRL: logit = g(s) + gamma (1 - done) phi(s') - phi(s) - log pi(a|s), linear in the
  // parameters [w_g, w_phi, b] of g = w_g^T psi + b and phi = w_phi^T psi on state features psi.
  const Eigen::Index ne = expert.size(), na = agent.size();
  if (agent_log_pi.size() != na || expert_log_pi.size() != ne)
    throw Error("irl: " + std::string(base::EnumName(options_.update)) +
                " needs log pi(a|s) on both sample sets");
  const kernels::StateActionKernel sk(k, 1);
  Eigen::MatrixXd S(ne + na, expert.dim()), NS(ne + na, expert.dim());
  S << expert.states, agent.states;
  NS << expert.next_states, agent.next_states;
  Eigen::VectorXd done(ne + na), y(ne + na), offset(ne + na);
  done << expert.done, agent.done;
  y << Eigen::VectorXd::Ones(ne), Eigen::VectorXd::Zero(na);
  offset << -expert_log_pi, -agent_log_pi;
  const std::uint64_t lseed = base::StreamSeed(seed, base::Stream::kDiscriminator, 0);
  const Eigen::Index half = options_.discriminator.landmarks / 2;
  std::vector<Eigen::Index> li = SampleRows(ne, half, lseed);
  for (Eigen::Index j :
       SampleRows(na, options_.discriminator.landmarks - half, base::SplitMix64(lseed)))
    li.push_back(ne + j);
  const Eigen::MatrixXd L = S(li, Eigen::all);
  if (options_.fixed_landmarks && !fixed_map_)
    fixed_map_ = NystromFeatureMap(sk, standardizer_, L, Eigen::VectorXi::Zero(L.rows()));
  const NystromFeatureMap map =
      fixed_map_ ? *fixed_map_
                 : NystromFeatureMap(sk, standardizer_, L, Eigen::VectorXi::Zero(L.rows()));
  const Eigen::VectorXi zeros = Eigen::VectorXi::Zero(ne + na);
  const Eigen::MatrixXd psi = map.Map(S, zeros), psi_next = map.Map(NS, zeros);
  const Eigen::Index p = map.dim();
  Eigen::MatrixXd X(ne + na, 2 * p + 1);
  X.leftCols(p) = psi;
  X.middleCols(p, p) = gamma_ * ((1.0 - done.array()).matrix().asDiagonal() * psi_next) - psi;
  X.col(2 * p).setOnes();
  DiscriminatorReport rep;
  Eigen::VectorXd theta;
  if (options_.update == ContinuousUpdate::kVairl) {
    VairlDesign design{X, psi, psi_next, done, y, offset, gamma_};
    theta = FitVairl(design, options_, vairl_beta_, &rep);
    vairl_beta_ = rep.bottleneck_beta_next;
  } else {
    theta = FitDiscriminator(X, y, offset, options_.discriminator,
                             base::StreamSeed(seed, base::Stream::kDiscriminator, 1), &rep);
  }
  reward_.SetAirl(map.Expansion(theta.head(p)), theta(2 * p), map.Expansion(theta.segment(p, p)),
                  h_abs);
  FloorAbsorbing(agent, h_abs, &agent_log_pi);
  return rep;
}

DiscriminatorReport ContinuousIrl::UpdateGanGcl(const base::Transitions& agent,
                                                const Eigen::VectorXd& agent_log_pi,
                                                const base::Transitions& expert,
                                                const Eigen::VectorXd& expert_log_pi,
                                                std::uint64_t seed, double h_abs) {
  // Trajectory logit sum_t (w^T phi(s_t, a_t) - log pi(a_t|s_t)) - log Z: features summed over
  // each segment, the offset -sum_t log pi, the constant column for -log Z (file comment).
  const Eigen::Index ne = expert.size(), na = agent.size();
  if (agent_log_pi.size() != na || expert_log_pi.size() != ne)
    throw Error("irl: gan-gcl needs log pi(a|s) on both sample sets");
  const auto seg_e = TrajectorySegments(expert, options_.gcl_segment);
  const auto seg_a = TrajectorySegments(agent, options_.gcl_segment);
  const kernels::StateActionKernel sak(kernels::Kernel(kernel_), demos_.num_actions);
  const std::uint64_t lseed = base::StreamSeed(seed, base::Stream::kDiscriminator, 0);
  const Eigen::Index half = options_.discriminator.landmarks / 2;
  const std::vector<Eigen::Index> le = SampleRows(ne, half, lseed);
  const std::vector<Eigen::Index> la =
      SampleRows(na, options_.discriminator.landmarks - half, base::SplitMix64(lseed));
  Eigen::MatrixXd L(static_cast<Eigen::Index>(le.size() + la.size()), expert.dim());
  Eigen::VectorXi LA(L.rows());
  L << expert.states(le, Eigen::all), agent.states(la, Eigen::all);
  LA << expert.actions(le), agent.actions(la);
  if (options_.fixed_landmarks && !fixed_map_)
    fixed_map_ = NystromFeatureMap(sak, standardizer_, L, LA);
  const NystromFeatureMap map =
      fixed_map_ ? *fixed_map_ : NystromFeatureMap(sak, standardizer_, L, LA);
  const Eigen::Index p = map.dim();
  const auto ns = static_cast<Eigen::Index>(seg_e.size() + seg_a.size());
  Eigen::MatrixXd X = Eigen::MatrixXd::Zero(ns, p + 1);
  Eigen::VectorXd y(ns), offset(ns);
  Eigen::Index row = 0;
  auto add = [&](const base::Transitions& data, const Eigen::VectorXd& log_pi,
                 const std::vector<std::pair<Eigen::Index, Eigen::Index>>& segs, double label) {
    const Eigen::MatrixXd phi = map.Map(data.states, data.actions);
    for (const auto& [b, e] : segs) {
      X.row(row).head(p) = phi.middleRows(b, e - b).colwise().sum();
      offset(row) = -log_pi.segment(b, e - b).sum();
      y(row) = label;
      ++row;
    }
  };
  add(expert, expert_log_pi, seg_e, 1.0);
  add(agent, agent_log_pi, seg_a, 0.0);
  X.col(p).setOnes();
  DiscriminatorReport rep;
  const Eigen::VectorXd theta =
      FitDiscriminator(X, y, offset, options_.discriminator,
                       base::StreamSeed(seed, base::Stream::kDiscriminator, 1), &rep);
  reward_.SetGanGcl(map.Expansion(theta.head(p)), h_abs);
  FloorAbsorbing(agent, h_abs, &agent_log_pi);
  return rep;
}

void ContinuousIrl::FloorAbsorbing(const base::Transitions& agent, double h_abs,
                                   const Eigen::VectorXd* agent_log_pi) {
  if (!options_.absorbing || !options_.absorbing_floor || !(h_abs < 0.0)) return;
  reward_.set_absorbing_reward(
      std::min(reward_.absorbing_reward(), reward_.StateRewards(agent, agent_log_pi).minCoeff()));
}

void ContinuousIrl::OnRollout(int iteration, const base::Transitions& data) {
  if (iteration % options_.ppo_iterations != 0) return;
  // The last rollout of this IRL iteration: the fresh agent samples of pi_k (the policy now).
  batch_ = data;
  const auto j = static_cast<std::uint64_t>(iteration / options_.ppo_iterations);
  const std::uint64_t draw = base::StreamSeed(seed_, base::Stream::kDiscriminator, 2 + j);
  if (options_.update == ContinuousUpdate::kGanGcl) {
    // Whole segments, drawn in random order while they fit in max_expert_samples (at least
    // one), kept in file order so that TrajectorySegments finds them again.
    const auto segs = TrajectorySegments(demos_, options_.gcl_segment);
    std::vector<std::size_t> chosen;
    Eigen::Index total = 0;
    for (Eigen::Index s : SampleRows(static_cast<Eigen::Index>(segs.size()),
                                     static_cast<Eigen::Index>(segs.size()), draw)) {
      const auto& [b, e] = segs[static_cast<std::size_t>(s)];
      if (!chosen.empty() && total + (e - b) > options_.max_expert_samples) continue;
      chosen.push_back(static_cast<std::size_t>(s));
      total += e - b;
    }
    std::sort(chosen.begin(), chosen.end());
    std::vector<Eigen::Index> rows;
    for (std::size_t s : chosen)
      for (Eigen::Index i = segs[s].first; i < segs[s].second; ++i) rows.push_back(i);
    expert_fit_ = SelectTransitions(demos_, rows);
  } else {
    expert_fit_ =
        SelectTransitions(demos_, SampleRows(demos_.size(), options_.max_expert_samples, draw));
  }
  if (options_.update == ContinuousUpdate::kAirl || options_.update == ContinuousUpdate::kVairl ||
      options_.update == ContinuousUpdate::kGanGcl) {
    if (trainer_ == nullptr) throw Error("ContinuousIrl: not attached to a trainer");
    batch_log_pi_ = LogPolicyAt(trainer_->policy(), batch_.states, batch_.actions);
    expert_log_pi_ = LogPolicyAt(trainer_->policy(), expert_fit_.states, expert_fit_.actions);
  }
}

policy::CallbackAction ContinuousIrl::OnIteration(const policy::IterationSummary& s) {
  if (s.episodes_finished > 0 && std::isfinite(s.mean_return)) {
    return_sum_ += s.mean_return * s.episodes_finished;
    return_count_ += s.episodes_finished;
  }
  if (s.iteration % options_.ppo_iterations != 0) return policy::CallbackAction::kContinue;
  const auto t0 = std::chrono::steady_clock::now();
  IrlIteration rec;
  rec.irl_iteration = s.iteration / options_.ppo_iterations;
  rec.ppo_iteration = s.iteration;
  rec.env_steps = s.env_steps;
  rec.eval_return = s.eval_return;
  rec.episodes_finished = return_count_;
  rec.true_return = return_count_ > 0 ? return_sum_ / return_count_ : std::nan("");
  return_sum_ = 0.0;
  return_count_ = 0;
  step_ = options_.step * std::pow(static_cast<double>(rec.irl_iteration), -options_.step_power);
  if (options_.update == ContinuousUpdate::kFunctional) rec.step = step_;
  std::optional<LearnedReward> kept;
  if (options_.freeze_accuracy > 0.0) kept.emplace(reward_);
  rec.discriminator = Update(batch_, batch_log_pi_, expert_fit_, expert_log_pi_,
                             base::StreamSeed(seed_, base::Stream::kDiscriminator,
                                              1000 + static_cast<std::uint64_t>(rec.irl_iteration)),
                             &rec.absorbing_log_ratio);
  if (kept && rec.discriminator.accuracy <= options_.freeze_accuracy) {
    reward_ = std::move(*kept);  // the discriminator cannot tell them apart: keep the reward
    rec.reward_updated = 0;
  }
  rec.reward_rkhs_norm = reward_.RkhsNorm();
  rec.reward_centers = reward_.num_centers();
  rec.absorbing_reward = reward_.absorbing_reward();
  rec.mean_learned_reward = reward_.StateRewards(batch_, &batch_log_pi_).mean();
  if (trainer_ != nullptr) {
    const policy::SoftmaxPolicy& pi = trainer_->policy();
    const Eigen::MatrixXd now = pi.Logits(batch_.states);
    const Eigen::MatrixXd before = previous_policy_ ? previous_policy_->Logits(batch_.states)
                                                    : Eigen::MatrixXd::Zero(now.rows(), now.cols());
    rec.kl = policy::MeanKl(now, before);
    previous_policy_.emplace(pi);
  }
  rec.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rec.wall_seconds = s.wall_seconds + rec.seconds;
  records_.push_back(rec);
  return policy::CallbackAction::kContinue;
}

}  // namespace rkhs::irl
