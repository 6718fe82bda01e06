// rkhs/experiments/chain_mirror_descent_experiment.hpp — the experiment kind
// "chain-mirror-descent" (open problems (b) and (c) of seed 004, "A fundamental
// inequality", "Sampling requirement" and "Theoretical problems unsolved").
//
// RKHS-PPO's mirror descent run on the 1-D chain of rkhs::reference, where Q^{pi_k} of every
// iterate is known to quadrature accuracy (reference::ChainPolicyEvaluator):
//
//   pi_1 uniform (f_1 = 0); for k = 1..K:
//     n_k = samples.* (constant, power, or the seed's rules reading ||f_k||_H)
//     draw n_k fresh transitions s ~ U[0,1], a ~ pi_k(.|s) (or uniform: fit.actions),
//       s' ~ P(.|s,a), pi_k(.|s')
//       (StreamSeed(seed, kChainMirrorDescent, k))
//     Q_hat_k by fixed-point KRR (expected next action, raw states, fixed kernel: one RKHS)
//     Q^{pi_k} by the Nystrom solve on reference.nodes nodes (its halved-grid error recorded)
//     Delta_k = schedule.* ;  f_{k+1} = f_k + Delta_k Q_hat_k   (policy::SoftmaxPolicy, exact)
//
// and per iteration (metrics.csv, one row per k):
//   q_linf_error     ||Q^{pi_k} - Q_hat_k||_inf over measure.grid_points states x every action
//   q_linf_error_pi_k    max_s sum_a pi_k(a|s) |Q^{pi_k} - Q_hat_k|(s, a)  (the actions pi_k takes)
//   q_linf_error_greedy  max_s |Q^{pi_k} - Q_hat_k|(s, a*(s)), a* = the optimal action
//   q_l2_error       ||Q^{pi_k} - Q_hat_k||_{L2(nu x pi_k)} on the same grid (nu uniform)
//   linf_over_step   q_linf_error / Delta_k  (the theory wants it bounded: eps_k <~ Delta_k)
//   value_gap        E_nu[V* - V^{pi_k}] (V* by policy iteration on the nodes)
//   policy_rkhs_norm_start, policy_rkhs_norm   ||f_k||_H, ||f_{k+1}||_H (exact: one RKHS)
//   q_rkhs_norm      ||Q_hat_k||_H
//   q_true_rkhs_norm_lb, q_true_rkhs_norm_lb_half
//                    lower bounds on ||Q^{pi_k}||_H: the norm of the ridge interpolant of
//                    Q^{pi_k} on M = measure.norm_points uniform states (and on (M+1)/2), ridge
//                    measure.norm_ridge. The minimizer f of ||f||^2 + |f(X) - y|^2 / rho has
//                    ||f||_H <= ||Q||_H whenever Q is in H (Q itself scores ||Q||^2), and the
//                    bound grows with M; a bound that keeps growing with M says Q^{pi_k} may not
//                    be in H at all, or is far larger than either.
//   kl, policy_entropy, the solver's report, the reference's discretization error, timings.
// lambda_k: fit.lambda_rule = fixed (fit.lambda_scale c) or seed-gaussian (c n_k^{-1/2} log n_k,
// the seed's Gaussian prescription with d = 1).
#pragma once

#include <cstdint>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/step_schedule.hpp"
#include "rkhs/reference/chain.hpp"

namespace rkhs::experiments {

/// Which actions the fresh samples take (the next action is always pi_k's, in expectation).
enum class ChainBehavior { kPolicy, kUniform };
constexpr auto EnumNamesOf(ChainBehavior) {
  return base::EnumTable<ChainBehavior, 2>{
      "behaviour", {{{ChainBehavior::kPolicy, "policy"}, {ChainBehavior::kUniform, "uniform"}}}};
}

enum class ChainLambdaRule { kFixed, kSeedGaussian };
constexpr auto EnumNamesOf(ChainLambdaRule) {
  return base::EnumTable<ChainLambdaRule, 2>{
      "lambda rule",
      {{{ChainLambdaRule::kFixed, "fixed"}, {ChainLambdaRule::kSeedGaussian, "seed-gaussian"}}}};
}

/// The keys of a chain-mirror-descent config (besides experiment.kind and experiment.name).
struct ChainMirrorDescentOptions {
  std::uint64_t seed = 0;  ///< experiment.seed: every iteration's samples
  /// chain.*: the chain (dim must be 1). Defaults here: smooth reward, gamma = 0.9.
  reference::ChainOptions chain;
  /// reference.nodes: quadrature nodes of each Q^{pi_k} solve (odd). Default 801: one LU of
  /// 801 x 801 per iteration, halved-grid error ~1e-5 (measured and recorded each iteration).
  int reference_nodes = 801;
  int iterations = 30;                      ///< training.iterations K
  policy::StepSchedule::Options step;       ///< schedule.* (Delta_k)
  policy::SampleSchedule::Options samples;  ///< samples.* (n_k; seed rules read ||f_k||_H)
  kernels::KernelParams kernel;             ///< kernel.* (default Gaussian, bandwidth 0.1)
  /// krr.*: the fit's solver settings (lambda from fit.*, gamma from the chain, no
  /// standardization: every Q_hat_k in one RKHS).
  eval::FixedPointKrr::Options krr;
  ChainLambdaRule lambda_rule = ChainLambdaRule::kSeedGaussian;  ///< fit.lambda_rule
  double lambda_scale = 1e-4;                                    ///< fit.lambda_scale c
  /// fit.actions: a ~ pi_k (on-policy, the default) or a ~ uniform (every action covered; the
  /// expected-next-action fixed point is still Q^{pi_k}).
  ChainBehavior behavior = ChainBehavior::kPolicy;
  int grid_points = 1001;    ///< measure.grid_points: states of the sup-norm grid
  int norm_points = 201;     ///< measure.norm_points M of the ||Q^{pi_k}||_H bound (0: off)
  double norm_ridge = 1e-9;  ///< measure.norm_ridge rho (k(x, x) = 1 for the Gaussian kernel)

  ChainMirrorDescentOptions();
  static const base::OptionSchema<ChainMirrorDescentOptions>& Schema();
  bool IsValid(std::string* why) const;
  /// lambda at sample size n.
  double Lambda(int n) const;
};

/// The registry entry of kind "chain-mirror-descent".
ExperimentKind ChainMirrorDescentExperimentKind();

}  // namespace rkhs::experiments
