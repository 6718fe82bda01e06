// rkhs/experiments/sample_complexity_experiment.hpp — the experiment kind "sample-complexity"
// (seed 004's convergence slides): one run draws n transitions of a reference problem
// (rkhs::reference, problem.type: the chain on [0,1]^d, a Garnet MDP, or the kinked chain: a
// state-dependent policy, two actions, gamma 0.9, the reward |x - c_a|) with the run's seed, fits fixed-point
// KRR by its closed form and by kernel gradient descent, and measures
//     l2_error   = ||Q^pi - Q_hat||_{L2(nu x pi)}  on `sample.test_samples` fresh draws (s, a)
//     linf_error = max |Q^pi - Q_hat|              over the problem's grid x every action
//                                                  (summary: linf_state, linf_action, where).
// Sweeping sample.n and the seed gives the error-against-n curves whose log-log slopes
// experiments/plot/sample_complexity.py fits and draws beside the theory's.
//
// lambda follows rate.lambda_rule:
//   seed    the seed's prescription for rate.regime, times rate.lambda_scale c:
//             sobolev, ntk  lambda = c n^{-(d/2)/(2s+d)}      (s = rate.smoothness)
//             gaussian      lambda = c n^{-1/2} |log n|^d
//             tabular       lambda = c / n                   (the seed gives none: a constant
//                                                             ridge lambda n = c per cell count)
//   power   lambda = c n^{-p} (p = rate.lambda_power), e.g. the classical KRR choice
//           p = 2s/(2s+d);
//   fixed   lambda = c.
// The theory slope of the L2 error (summary theory_slope): sobolev and ntk -s/(2s+d); gaussian
// and tabular -1/2 (log factors dropped). In the sobolev regime s is, as in the seed, the
// smoothness of Q^pi: rate.smoothness if set, else the reference problem's QSmoothness() (the
// chain's |x - c_a|^2.5 reward: Q^pi in H^{3-eps}, s = 3; the kinked chain's |x - c_a|: s = 3/2;
// an infinitely smooth Q^pi gives the limit -1/2), the kernel's order only when the problem
// defines none. In the ntk regime s is the kernel's order. The ntk and tabular lambda rules and
// theory slopes are the project's own (the seed gives no rate for them). The kernel's own Sobolev order (summary kernel_order): Matern nu gives
// nu + d/2; the ReLU NTK on (x, bias) (d + 1)/2 (its RKHS on the sphere S^d is H^{(d+1)/2},
// Bietti & Mairal 2019; an approximation here since the inputs are not on the sphere).
// The seed's lambda rule uses s = rate.smoothness or the kernel's order (summary
// lambda_smoothness), as every committed run did; the seed's own lambda would use Q^pi's s.
//
// Estimators (summary estimators.<name>, one metrics.csv row each):
//   closed_form     beta* = (K + lambda n I - gamma C)^{-1} r by krr.solver (dense LU by
//                   default), or by large.solver when n > large.n_above (matrix-free GMRES or
//                   Nystrom for n beyond what an n x n matrix fits);
//   kgd             kernel GD with eta = 1/n, alpha = lambda, after exactly the prescribed
//                   T = ceil(kgd.t_constant log n) iterations (seed: T >= C log n);
//   kgd_long        kernel GD after T' = ceil(kgd.long_t_constant log n) iterations (default
//                   C' = 1000): the seed's T is far from enough when alpha = lambda is small
//                   (the ridge modes contract by 1 - lambda per step, so convergence needs
//                   ~log(1/tol) / lambda steps: 1e5-1e6 here, which the solver's automatic cap
//                   refuses); both T's are reported, with the relative residual each reaches.
// KGD is skipped for n > kgd.max_n, kgd_long for n > kgd.long_max_n (an n x n matrix and T'
// passes over it). A truncated KGD's coefficients are its T-th iterate, measured as such.
// Random streams: the training sample from StreamSeed(seed, kReferenceSample, 0), the test
// sample from StreamSeed(seed, kReferenceTest, 0), the solver's own from kKrrSeed.
#pragma once

#include <cstdint>
#include <string>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/reference/chain.hpp"
#include "rkhs/reference/garnet_reference.hpp"
#include "rkhs/reference/kinked_chain.hpp"

namespace rkhs::experiments {

enum class ReferenceType { kChain, kGarnet, kKinkedChain };
enum class RateRegime { kGaussian, kSobolev, kTabular, kNtk };
enum class LambdaRule { kSeed, kPower, kFixed };
constexpr auto EnumNamesOf(ReferenceType) {
  return base::EnumTable<ReferenceType, 3>{"reference problem",
                                           {{{ReferenceType::kChain, "chain"},
                                             {ReferenceType::kGarnet, "garnet"},
                                             {ReferenceType::kKinkedChain, "kinked-chain"}}}};
}
constexpr auto EnumNamesOf(RateRegime) {
  return base::EnumTable<RateRegime, 4>{"rate regime",
                                        {{{RateRegime::kGaussian, "gaussian"},
                                          {RateRegime::kSobolev, "sobolev"},
                                          {RateRegime::kTabular, "tabular"},
                                          {RateRegime::kNtk, "ntk"}}}};
}
constexpr auto EnumNamesOf(LambdaRule) {
  return base::EnumTable<LambdaRule, 3>{"lambda rule",
                                        {{{LambdaRule::kSeed, "seed"},
                                          {LambdaRule::kPower, "power"},
                                          {LambdaRule::kFixed, "fixed"}}}};
}

/// The keys of a sample-complexity config (besides experiment.kind and experiment.name).
struct SampleComplexityOptions {
  std::uint64_t seed = 0;  ///< experiment.seed: the repetition (training and test samples)
  ReferenceType problem = ReferenceType::kChain;  ///< problem.type
  reference::ChainOptions chain;                  ///< chain.*
  reference::GarnetReferenceOptions garnet;       ///< garnet.*
  reference::KinkedChainOptions kinked_chain;     ///< kinked_chain.*
  int n = 1024;                                   ///< sample.n: transitions drawn
  int test_samples = 4096;       ///< sample.test_samples: fresh (s, a) draws for the L2 error
  kernels::KernelParams kernel;  ///< kernel.*
  /// krr.*: the closed form's solver settings (lambda, gamma and seed come from rate.*,
  /// the problem and experiment.seed).
  eval::FixedPointKrr::Options krr;
  RateRegime regime = RateRegime::kGaussian;   ///< rate.regime
  LambdaRule lambda_rule = LambdaRule::kSeed;  ///< rate.lambda_rule
  double lambda_scale = 1.0;                   ///< rate.lambda_scale: c
  double lambda_power = 0.5;                   ///< rate.lambda_power: p of the power rule
  double smoothness = 0.0;                     ///< rate.smoothness: s (0: the kernel's)
  bool kgd = true;                             ///< kgd.enabled
  int kgd_max_n = 4096;                        ///< kgd.max_n
  double kgd_t_constant = 10.0;                ///< kgd.t_constant: C of T = ceil(C log n)
  int kgd_long_max_n = 1024;                   ///< kgd.long_max_n
  double kgd_long_t_constant = 1000.0;         ///< kgd.long_t_constant: C' of T' = ceil(C' log n)
  int large_n_above = 1 << 30;                 ///< large.n_above
  eval::SolverType large_solver = eval::SolverType::kGmres;  ///< large.solver
  bool large_matrix_free = true;                             ///< large.matrix_free
  int large_landmarks = 2048;                                ///< large.landmarks (nystrom)

  static const base::OptionSchema<SampleComplexityOptions>& Schema();
  bool IsValid(std::string* why) const;

  /// s of the lambda rule (rate.smoothness, or the kernel's Sobolev order when 0) for
  /// dimension d.
  double Smoothness(int dim) const;
  /// The kernel's Sobolev order for dimension d (0 if it has none).
  double KernelOrder(int dim) const;
  /// s of the theory slope for dimension d given the problem's QSmoothness() (file comment).
  double TheorySmoothness(int dim, double q_smoothness) const;
  /// lambda of rate.lambda_rule at sample size n, dimension d.
  double Lambda(int n, int dim) const;
  /// The theory's L2 slope in n for dimension d, given the problem's QSmoothness().
  double TheorySlope(int dim, double q_smoothness) const;
};

/// The registry entry of kind "sample-complexity".
ExperimentKind SampleComplexityExperimentKind();

}  // namespace rkhs::experiments
