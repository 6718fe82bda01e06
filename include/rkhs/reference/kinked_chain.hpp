// rkhs/reference/kinked_chain.hpp — the second reference problem of the sample-complexity study,
// built to differ from ChainProblem's defaults in the structure the rates may depend on: a
// state-dependent policy, two actions, gamma = 0.9 and a reward with a kink.
//
// State x in [0, 1] (d = 1), actions a in {0, 1}: the chain's dynamics (chain.hpp) with
// A = 2, x' = clip(x + delta_a + noise xi, 0, 1), delta_a = shift (a - 1/2), xi ~ N(0, 1);
// the reward rho(x, a) = |x - c_a| with c_0 = 1/3, c_1 = 2/3 (the chain's `sobolev` family with
// q = 1: a kink at c_a); the policy steers towards the middle,
//     pi(1 | x) = floor + (1 - 2 floor) / (1 + exp((x - 1/2) / width)),   pi(0 | x) = 1 - pi(1 | x)
// (action 1 moves right: mostly right on the left half, mostly left on the right half, never
// below `floor`); nu = uniform on [0, 1].
//
// Q^pi exactly: since pi depends on the state, the chain's reduction to a fixed action sequence
// does not apply; Q^pi is ChainPolicyEvaluator's Nystrom solve under pi on `nodes` nodes (the
// trapezoid rule, one dense LU, q(x, a) = rho(x, a) + gamma (P_a V)(x) with P_a V tabulated and
// interpolated, rho exact), its discretization error measured on the halved grid.
//
// Smoothness of Q^pi (the s of seed 004's Sobolev rate n^{-s/(2s+d)}): Q^pi(., a) = rho(., a) +
// gamma g_a with g_a = P_a V^pi = Phi(-(x + delta_a)/sigma) V(0) + (1 - Phi((1 - x -
// delta_a)/sigma)) V(1) + int_0^1 V(y) phi_sigma(y - x - delta_a) dy, which is C^infinity in x
// for any bounded V (the policy and V's own kinks enter only under the Gaussian integral). So
// Q^pi(., a) is exactly as smooth as |x - c_a|: in H^s(0, 1) iff s < 3/2 (a cut-off |x| has a
// Fourier transform decaying like |w|^-2, and int (1 + w^2)^s |w|^-4 dw < infinity iff s < 3/2).
// QSmoothness() = 3/2, the supremum (not attained): the theory slope -s/(2s+d) = -3/8 in d = 1.
//
// The finite version (`states` = S >= 2): the S nodes y_j = j / (S - 1) with the chain's
// transition matrices at those nodes (ChainProblem::TransitionMatrices: rows sum to 1), rewards
// rho(y_j, a) and the policy at the nodes, as a TabularReference (states encoded 0..S-1, Q^pi
// exact by tabular::EvaluatePolicy): the same structure on a finite state set, for the delta
// kernel (the tabular regime).
#pragma once

#include <memory>
#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/reference/chain.hpp"
#include "rkhs/reference/reference_problem.hpp"
#include "rkhs/reference/tabular_reference.hpp"

namespace rkhs::reference {

struct KinkedChainOptions {
  /// Discount in [0, 1). Default 0.9 (the first chain's sweeps used 0.5).
  double gamma = 0.9;
  /// delta_a = shift (a - 1/2): each action moves by shift / 2. Default 0.2 (moves of 0.1).
  double shift = 0.2;
  /// Transition noise sigma. Default 0.1, as the chain's.
  double noise = 0.1;
  /// The policy's smallest action probability, in [0, 1/2). Default 0.1: every action is taken
  /// everywhere (the L2(nu x pi) error sees both), with probabilities 0.1 to 0.9.
  double policy_floor = 0.1;
  /// The logistic's width in state units (> 0). Default 0.1: the policy turns over ~0.4 of the
  /// state space.
  double policy_width = 0.1;
  /// Nodes of the Nystrom solve (odd, so the halved grid nests). Default 1001: halved-grid error
  /// 2.3e-6 (gamma 0.9), three orders below the smallest errors the sweeps measure.
  int nodes = 1001;
  /// 0: the continuous problem on [0, 1]; S >= 2: the finite chain on S nodes (file comment).
  int states = 0;

  static const base::OptionSchema<KinkedChainOptions>& Schema();
  bool IsValid(std::string* why) const;
  /// The chain's options of these dynamics and this reward (d = 1, A = 2, sobolev, q = 1).
  ChainOptions Chain() const;
};

/// pi(a | S_i) of the kinked chain (file comment) for the rows of S (n x 1, positions in [0, 1]).
Eigen::MatrixXd KinkedChainPolicy(const KinkedChainOptions& options,
                                  const Eigen::Ref<const Eigen::MatrixXd>& states);

/// The continuous problem (options.states == 0).
class KinkedChainProblem final : public ReferenceProblem {
 public:
  /// Solves for Q^pi. Throws rkhs::Error for invalid options or states > 0.
  explicit KinkedChainProblem(KinkedChainOptions options);

  const KinkedChainOptions& options() const { return options_; }
  const ChainProblem& chain() const { return chain_; }
  int dim() const override { return 1; }
  int num_actions() const override { return 2; }
  double gamma() const override { return options_.gamma; }
  /// s ~ U[0, 1], a ~ pi(. | s), s' ~ P, a' ~ pi(. | s') (ChainProblem::SampleUnder).
  base::Transitions Sample(Eigen::Index n, std::mt19937_64& rng) const override;
  Eigen::MatrixXd Q(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  Eigen::MatrixXd Policy(const Eigen::Ref<const Eigen::MatrixXd>& states) const override;
  /// 20000 equally spaced states with both end points (the chain's 1-D grid).
  Eigen::MatrixXd LinfGrid() const override { return chain_.LinfGrid(); }
  double DiscretizationError() const override { return solution_.discretization_error; }
  std::string Describe() const override;
  /// 3/2 (file comment).
  double QSmoothness() const override { return chain_.QSmoothness(); }

 private:
  KinkedChainOptions options_;
  ChainProblem chain_;
  ChainPolicy policy_;
  ChainPolicyEvaluator evaluator_;
  ChainPolicySolution solution_;
};

/// The finite version on options.states nodes. Throws rkhs::Error for invalid options or
/// states < 2.
TabularReference KinkedChainTabular(const KinkedChainOptions& options);

/// The continuous or the finite problem, as options.states says.
std::unique_ptr<ReferenceProblem> MakeKinkedChain(const KinkedChainOptions& options);

}  // namespace rkhs::reference
