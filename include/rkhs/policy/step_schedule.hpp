// rkhs/step_schedule.hpp — step sizes Delta_k and sample sizes n_k of RKHS-PPO
// (docs/design.md §4; seed 004, "A fundamental inequality" and "Sampling requirement").
//
// The mirror-descent step f_{k+1} = f_k + Delta_k Q_hat_k (iterations k = 1, 2, ...) uses
//   power       Delta_k = c k^{-p}      (p = 1/2 balances optimization and estimation error in
//                                        min_k E[V* - V^{pi_k}] <= (sum 2 Delta_k eps_k + C) /
//                                        sum Delta_k; p > 1 stalls since sum Delta_k < inf)
//   constant    Delta_k = c
//   kl-target   the largest Delta in [0, max_step] with
//                 mean_s KL(pi_k exp(Delta Q) / Z || pi_k) <= kl_target
//               over the iteration's states; KL(Delta) is non-decreasing in Delta >= 0
//               (dKL/dDelta = Delta Var_{pi_Delta}(Q) >= 0), so a bracket [0, Delta_hi] is grown
//               by doubling and refined by bisection.
// Sample sizes: n_k = n0 (constant) or n_k = ceil(n0 k^q) capped at max_samples, or one of the
// seed's "Sampling requirement" rules (seed 004; N = ||pi_k||_H, the RKHS norm of the policy's
// logit function f_k at the start of iteration k, g = 1 - c gamma, d the state dimension):
//   seed-gaussian  C N^{2/(1-eps)} k^{1/(1-eps)} / g^2 * log(N k / g)
//   seed-tabular   C [N^2 k / g^2 * log(N k / g) + (sqrt(k) N)^{4/(1+nu)}]
//   seed-ntk       C N^{2d} k^d / g^{(3d+1)/(d+1)}
//   seed-sobolev   C N^{2(2m+d)/(2m-d)} k^{(2m+d)/(2m-d)} / g^{(2m+d/2)/m}      (m > d/2)
// The seed states them up to constants (O(.)); C is the config key `constant`. A log factor is
// taken as max(1, log(.)) so it never shrinks the rule below its polynomial part. n_k is then
// ceil(.) clamped to [initial, max_samples]: from the uniform start (N = 0) n_1 = initial.
#pragma once

#include <Eigen/Dense>
#include <string>
#include <string_view>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::policy {

namespace limits {
/// The largest batch n_k a sample schedule accepts (initial, max_samples).
inline constexpr int kSamples = 10'000'000;
}  // namespace limits

enum class StepRule { kPower, kConstant, kKlTarget };
/// "power" | "constant" | "kl-target"; throws rkhs::Error naming `field` otherwise.
constexpr auto EnumNamesOf(StepRule) {
  return base::EnumTable<StepRule, 3>{"step rule",
                                      {{{StepRule::kPower, "power"},
                                        {StepRule::kConstant, "constant"},
                                        {StepRule::kKlTarget, "kl-target"}}}};
}

/// What a step-size decision found.
struct StepDecision {
  double step = 0.0;          ///< Delta_k
  double kl = 0.0;            ///< mean_s KL(pi_{k+1} || pi_k) at this step (nats)
  int solver_iterations = 0;  ///< kl-target: KL evaluations of the 1-D solve; 0 otherwise
  /// kl-target: false when the solve could not meet the target (e.g. non-finite Q); the step
  /// is then 0. Always true for the other rules.
  bool converged = true;
  std::string message;
};

class StepSchedule {
 public:
  struct Options {
    StepRule rule = StepRule::kPower;
    /// c > 0 of Delta_k = c k^{-p} (and the constant step). Default 0.3: the NumPy prototype's
    /// value for Q in return units (CartPole Q ~ 1 / (1 - gamma) = 100).
    double scale = 0.3;
    /// p >= 0 of Delta_k = c k^{-p}. Default 0.5, the seed's balanced exponent.
    double power = 0.5;
    /// kl-target: eps > 0 in nats. Default 0.01, a typical trust-region size.
    double kl_target = 0.01;
    /// kl-target: q >= 0 of the decaying target eps_k = kl_target k^-q. Default 0 (a constant
    /// target). A constant target keeps moving a solved policy by eps nats of Q_hat's noise in
    /// every iteration; a decaying one lets the moves shrink like the power schedule's.
    double kl_power = 0.0;
    /// kl-target: largest step considered (> 0). Default 1e3: a larger step makes the policy
    /// greedy in Q to double precision anyway.
    double max_step = 1e3;
    /// kl-target: accept Delta when kl_target (1 - kl_rtol) <= KL(Delta) <= kl_target.
    /// Default 1e-6 (the bisection reaches it in ~25 evaluations; far below sampling noise).
    double kl_rtol = 1e-6;
    /// kl-target: maximum number of KL evaluations. Default 200 (the bisection halves the
    /// bracket each time, so 200 reaches machine precision from any bracket).
    int max_evaluations = 200;

    /// Keys rule, c (= scale), power, kl_target, kl_power, max_step, kl_rtol, max_evaluations.
    static const base::OptionSchema<Options>& Schema();
    /// Schema().Validate: false with "KEY = VALUE: must ..." for the first invalid field.
    bool IsValid(std::string* why) const;
  };

  StepSchedule() = default;
  /// Throws rkhs::Error if the options are invalid.
  explicit StepSchedule(Options options);
  const Options& options() const { return options_; }

  /// Delta_k for the open-loop rules (power, constant); k >= 1. Throws rkhs::Error for kl-target
  /// (which needs the data; use Decide).
  double StepSize(int k) const;

  /// The step of iteration k >= 1. logits: f_k at the iteration's states (n x A); q: Q_hat_k at
  /// the same states (n x A). Open-loop rules return StepSize(k) and the resulting KL.
  StepDecision Decide(int k, const Eigen::Ref<const Eigen::MatrixXd>& logits,
                      const Eigen::Ref<const Eigen::MatrixXd>& q) const;

 private:
  Options options_;
};

/// mean_i KL(softmax(logits_i + step q_i) || softmax(logits_i)) in nats, by log-sum-exp.
double MeanKlAfterStep(const Eigen::Ref<const Eigen::MatrixXd>& logits,
                       const Eigen::Ref<const Eigen::MatrixXd>& q, double step);

enum class SampleRule { kConstant, kPower, kSeedGaussian, kSeedTabular, kSeedNtk, kSeedSobolev };
/// "constant" | "power" | "seed-gaussian" | "seed-tabular" | "seed-ntk" | "seed-sobolev".
constexpr auto EnumNamesOf(SampleRule) {
  return base::EnumTable<SampleRule, 6>{"sample-size rule",
                                        {{{SampleRule::kConstant, "constant"},
                                          {SampleRule::kPower, "power"},
                                          {SampleRule::kSeedGaussian, "seed-gaussian"},
                                          {SampleRule::kSeedTabular, "seed-tabular"},
                                          {SampleRule::kSeedNtk, "seed-ntk"},
                                          {SampleRule::kSeedSobolev, "seed-sobolev"}}}};
}

/// What a seed rule reads at iteration k besides k.
struct SampleContext {
  /// ||pi_k||_H: the RKHS norm of the policy's logit function f_k at the start of iteration k.
  double policy_rkhs_norm = 0.0;
  /// gamma of the Q fit (enters g = 1 - c gamma).
  double gamma = 0.99;
  /// State dimension d (the NTK and Sobolev exponents).
  int dim = 1;
};

/// n_k, the number of transitions collected in iteration k.
class SampleSchedule {
 public:
  struct Options {
    SampleRule rule = SampleRule::kConstant;
    /// n0 >= 1. Default 1000, the NumPy prototype's batch (a dense n x n solve stays ~50 ms).
    int initial = 1000;
    /// q >= 0 of n_k = ceil(n0 k^q). Default 0.5 (used only by the power rule).
    double power = 0.5;
    /// Cap on n_k (>= initial). Default 20000: the dense Q solve is O(n^3).
    int max_samples = 20000;
    /// Seed rules: the constant C > 0 in front of the O(.) rule. Default 1e-3: with gamma = 0.99
    /// and c = 1, 1/g^2 = 1e4, so seed-tabular asks C * 1e4 N^2 k log(.) ~ 10 N^2 k log(.).
    double constant = 1e-3;
    /// Seed rules: c in g = 1 - c gamma, in (0, 1/gamma). Default 1.
    double c = 1.0;
    /// seed-gaussian: eps in [0, 1) of the exponents 1/(1 - eps). Default 0.1.
    double epsilon = 0.1;
    /// seed-tabular: nu > -1 of the exponent 4/(1 + nu). Default 1.
    double nu = 1.0;
    /// seed-sobolev: smoothness m > d/2 of the Matern/Sobolev RKHS H^m. Default 2.5 (Matern 5/2
    /// in d = 4 has m = nu + d/2 = 4.5; set it to the kernel's).
    double smoothness = 2.5;
    /// Seed rules: the state dimension d; 0 = the environment's observation dimension. Default 0.
    int dim = 0;

    /// Keys rule, initial, power, max_samples, constant, c, epsilon, nu, smoothness, dim.
    static const base::OptionSchema<Options>& Schema();
    /// Schema().Validate: false with "KEY = VALUE: must ..." for the first invalid field.
    bool IsValid(std::string* why) const;
  };

  SampleSchedule() = default;
  /// Throws rkhs::Error if the options are invalid.
  explicit SampleSchedule(Options options);
  const Options& options() const { return options_; }

  /// n_k for k >= 1 (the seed rules read `context`; the others ignore it).
  int Size(int k, const SampleContext& context = {}) const;
  /// The seed rules' value before rounding and clamping (C times the rule); NaN for the others.
  double SeedRuleValue(int k, const SampleContext& context) const;
  /// True for the rules that read ||pi_k||_H.
  bool reads_policy_norm() const;

 private:
  Options options_;
};

}  // namespace rkhs::policy
