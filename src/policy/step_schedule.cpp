#include "rkhs/policy/step_schedule.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "rkhs/base/error.hpp"

namespace rkhs::policy {

using base::FormatReal;

const base::OptionSchema<StepSchedule::Options>& StepSchedule::Options::Schema() {
  using O = StepSchedule::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("rule", &O::rule,
               "the step-size rule: c k^-p, c, or the largest step with mean KL <= kl_target")
          .Add("c", &O::scale, "c > 0 of Delta_k = c k^-p (and the constant step)",
               base::FiniteAbove(0.0))
          .Add("power", &O::power, "p >= 0 of Delta_k = c k^-p", base::FiniteAtLeast(0.0))
          .Add("kl_target", &O::kl_target,
               "kl-target: eps > 0, the mean KL(pi_{k+1} || pi_k) per step [nats]",
               base::FiniteAbove(0.0))
          .Add("kl_power", &O::kl_power,
               "kl-target: q >= 0 of the decaying target eps_k = kl_target k^-q (0: constant)",
               base::FiniteAtLeast(0.0))
          .Add("max_step", &O::max_step, "kl-target: the largest step considered",
               base::FiniteAbove(0.0))
          .Add("kl_rtol", &O::kl_rtol,
               "kl-target: accept eps (1 - kl_rtol) <= KL <= eps, in (0, 1)",
               base::InOpen(0.0, 1.0))
          .Add("max_evaluations", &O::max_evaluations, "kl-target: KL evaluations at most",
               base::InRange(1, 1000));
  return schema;
}

bool StepSchedule::Options::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
}

StepSchedule::StepSchedule(Options options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}

double StepSchedule::StepSize(int k) const {
  if (k < 1) throw Error(FieldValue("iteration", k) + ": step sizes are defined for k >= 1");
  switch (options_.rule) {
    case StepRule::kPower:
      return options_.scale * std::pow(static_cast<double>(k), -options_.power);
    case StepRule::kConstant:
      return options_.scale;
    case StepRule::kKlTarget:
      break;
  }
  throw Error("step.rule = kl-target: the step depends on the data; use StepSchedule::Decide");
}

double MeanKlAfterStep(const Eigen::Ref<const Eigen::MatrixXd>& logits,
                       const Eigen::Ref<const Eigen::MatrixXd>& q, double step) {
  if (logits.rows() != q.rows() || logits.cols() != q.cols())
    throw Error("mean KL: logits are " + std::to_string(logits.rows()) + " x " +
                std::to_string(logits.cols()) + " but q is " + std::to_string(q.rows()) + " x " +
                std::to_string(q.cols()));
  const Eigen::Index n = logits.rows(), A = logits.cols();
  if (n == 0) return 0.0;
  // Per state: KL = step (E_{p'}[q] - q_ref) - log sum_a p_a exp(step (q_a - q_ref)), with
  // log p = l - lse(l) and q_ref = max_a q_a (all exponents <= 0: no overflow).
  double total = 0.0;
  Eigen::VectorXd logp(A), e(A);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double lmax = logits.row(i).maxCoeff();
    const double lse = lmax + std::log((logits.row(i).array() - lmax).exp().sum());
    logp = logits.row(i).transpose().array() - lse;
    const double qref = q.row(i).maxCoeff();
    e = logp.array() + step * (q.row(i).transpose().array() - qref);
    const double emax = e.maxCoeff();
    const Eigen::VectorXd w = (e.array() - emax).exp();
    const double wsum = w.sum();
    const double log_z = emax + std::log(wsum);  // log sum_a p_a exp(step (q_a - q_ref))
    const double mean_q = (w.array() * (q.row(i).transpose().array() - qref)).sum() / wsum;
    total += std::max(0.0, step * mean_q - log_z);
  }
  return total / static_cast<double>(n);
}

StepDecision StepSchedule::Decide(int k, const Eigen::Ref<const Eigen::MatrixXd>& logits,
                                  const Eigen::Ref<const Eigen::MatrixXd>& q) const {
  StepDecision d;
  if (options_.rule != StepRule::kKlTarget) {
    d.step = StepSize(k);
    d.kl = MeanKlAfterStep(logits, q, d.step);
    return d;
  }
  if (k < 1) throw Error(FieldValue("iteration", k) + ": step sizes are defined for k >= 1");
  if (!logits.allFinite() || !q.allFinite()) {
    d.converged = false;
    d.message = "kl-target: logits or Q are not finite; step set to 0";
    return d;
  }
  const double eps = options_.kl_target * std::pow(static_cast<double>(k), -options_.kl_power);
  const double lower_ok = eps * (1.0 - options_.kl_rtol);
  auto kl = [&](double step) {
    ++d.solver_iterations;
    return MeanKlAfterStep(logits, q, step);
  };
  // The whole range meets the target: the largest admissible step is max_step.
  const double kl_max = kl(options_.max_step);
  if (kl_max <= eps) {
    d.step = options_.max_step;
    d.kl = kl_max;
    d.message = "kl-target: KL(max_step) below the target; step = max_step";
    return d;
  }
  // Initial guess from KL(Delta) ~ Delta^2 mean_s Var_{pi_k}(Q) / 2.
  double mean_var = 0.0;
  for (Eigen::Index i = 0; i < logits.rows(); ++i) {
    const Eigen::ArrayXd p = (logits.row(i).array() - logits.row(i).maxCoeff()).exp();
    const Eigen::ArrayXd pn = p / p.sum();
    const double m = (pn * q.row(i).transpose().array()).sum();
    mean_var += (pn * (q.row(i).transpose().array() - m).square()).sum();
  }
  mean_var /= std::max<Eigen::Index>(1, logits.rows());
  double lo = 0.0, kl_lo = 0.0;
  double hi = mean_var > 0.0 ? std::min(options_.max_step, std::sqrt(2.0 * eps / mean_var))
                             : options_.max_step;
  double kl_hi = hi == options_.max_step ? kl_max : kl(hi);
  // Grow the bracket until KL(hi) > eps (KL(max_step) > eps bounds the loop).
  while (kl_hi <= eps && d.solver_iterations < options_.max_evaluations) {
    lo = hi;
    kl_lo = kl_hi;
    if (kl_lo >= lower_ok) {
      d.step = lo;
      d.kl = kl_lo;
      return d;
    }
    hi = std::min(options_.max_step, 2.0 * hi);
    kl_hi = hi == options_.max_step ? kl_max : kl(hi);
  }
  // Bisection on the monotone KL(Delta) - eps over [lo, hi] with KL(lo) <= eps < KL(hi).
  while (d.solver_iterations < options_.max_evaluations && kl_lo < lower_ok) {
    const double mid = 0.5 * (lo + hi);
    if (!(mid > lo && mid < hi)) break;  // the bracket cannot shrink further
    const double kl_mid = kl(mid);
    if (kl_mid <= eps) {
      lo = mid;
      kl_lo = kl_mid;
    } else {
      hi = mid;
    }
  }
  d.step = lo;
  d.kl = kl_lo;
  if (kl_lo < lower_ok) {
    d.converged = false;
    d.message = "kl-target: KL = " + std::to_string(kl_lo) + " after " +
                std::to_string(d.solver_iterations) + " evaluations, target " + std::to_string(eps);
  }
  return d;
}

const base::OptionSchema<SampleSchedule::Options>& SampleSchedule::Options::Schema() {
  using O = SampleSchedule::Options;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("rule", &O::rule, "the sample-size rule: n0, or ceil(n0 k^q) capped at max_samples")
          .Add("initial", &O::initial, "n0 >= 1, transitions per iteration",
               base::InRange(1, limits::kSamples))
          .Add("power", &O::power, "q >= 0 of n_k = ceil(n0 k^q)", base::FiniteAtLeast(0.0))
          .Add("max_samples", &O::max_samples, "cap on n_k (power and seed rules: >= initial)",
               base::InRange(1, limits::kSamples))
          .Add("constant", &O::constant, "seed rules: C in front of the seed's O(.) rule",
               base::FiniteAbove(0.0))
          .Add("c", &O::c, "seed rules: c of g = 1 - c gamma (g must be > 0)",
               base::FiniteAbove(0.0))
          .Add("epsilon", &O::epsilon, "seed-gaussian: eps of the exponents 1/(1 - eps)",
               base::InHalfOpen(0.0, 1.0))
          .Add("nu", &O::nu, "seed-tabular: nu of the exponent 4/(1 + nu)", base::FiniteAbove(-1.0))
          .Add("smoothness", &O::smoothness, "seed-sobolev: Sobolev smoothness m (> d/2)",
               base::FiniteAbove(0.0))
          .Add("dim", &O::dim, "seed rules: state dimension d; 0 = the environment's",
               base::InRange(0, 1'000'000))
          .Check([](const O& o) {
            return o.rule != SampleRule::kConstant && o.max_samples < o.initial
                       ? "max_samples = " + std::to_string(o.max_samples) +
                             ": must be >= initial = " + std::to_string(o.initial)
                       : std::string();
          });
  return schema;
}

bool SampleSchedule::Options::IsValid(std::string* why) const {
  return Schema().Validate(*this, why);
}

SampleSchedule::SampleSchedule(Options options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}

bool SampleSchedule::reads_policy_norm() const {
  return options_.rule != SampleRule::kConstant && options_.rule != SampleRule::kPower;
}

double SampleSchedule::SeedRuleValue(int k, const SampleContext& context) const {
  if (!reads_policy_norm()) return std::numeric_limits<double>::quiet_NaN();
  const Options& o = options_;
  const double g = 1.0 - o.c * context.gamma;
  if (!(g > 0.0))
    throw Error("samples.c = " + FormatReal(o.c) + ": 1 - c gamma = " + FormatReal(g) +
                " with gamma = " + FormatReal(context.gamma) + " (must be > 0)");
  const double d = o.dim > 0 ? o.dim : context.dim;
  if (!(d >= 1)) throw Error(FieldValue("samples.dim", d) + ": the state dimension must be >= 1");
  const double N = context.policy_rkhs_norm;
  if (!(N >= 0.0) || !std::isfinite(N))
    throw Error("policy RKHS norm = " + FormatReal(N) + ": the seed rules need a finite norm >= 0");
  const double kk = static_cast<double>(k);
  // max(1, log(.)): the log factor never shrinks the rule below its polynomial part.
  const double log_factor = std::max(1.0, std::log(N * kk / g));
  double v = 0.0;
  switch (o.rule) {
    case SampleRule::kSeedGaussian: {
      const double e = 1.0 / (1.0 - o.epsilon);
      v = std::pow(N, 2.0 * e) * std::pow(kk, e) / (g * g) * log_factor;
      break;
    }
    case SampleRule::kSeedTabular:
      v = N * N * kk / (g * g) * log_factor + std::pow(std::sqrt(kk) * N, 4.0 / (1.0 + o.nu));
      break;
    case SampleRule::kSeedNtk:
      v = std::pow(N, 2.0 * d) * std::pow(kk, d) / std::pow(g, (3.0 * d + 1.0) / (d + 1.0));
      break;
    case SampleRule::kSeedSobolev: {
      const double m = o.smoothness;
      if (!(2.0 * m > d))
        throw Error("samples.smoothness = " + FormatReal(m) +
                    ": seed-sobolev needs m > d/2 = " + FormatReal(d / 2.0));
      const double e = (2.0 * m + d) / (2.0 * m - d);
      v = std::pow(N, 2.0 * e) * std::pow(kk, e) / std::pow(g, (2.0 * m + d / 2.0) / m);
      break;
    }
    default:
      break;
  }
  return o.constant * v;
}

int SampleSchedule::Size(int k, const SampleContext& context) const {
  if (k < 1) throw Error(FieldValue("iteration", k) + ": sample sizes are defined for k >= 1");
  if (options_.rule == SampleRule::kConstant) return options_.initial;
  double n = 0.0;
  if (options_.rule == SampleRule::kPower) {
    n = std::ceil(options_.initial * std::pow(static_cast<double>(k), options_.power));
  } else {
    const double v = SeedRuleValue(k, context);
    // NaN (0 * inf) or +inf saturate at the cap; the floor is n0.
    n = std::isnan(v) ? options_.max_samples : std::max<double>(options_.initial, std::ceil(v));
  }
  return static_cast<int>(std::min<double>(n, options_.max_samples));
}

}  // namespace rkhs::policy
