// rkhs/search/implicit_trust_vi.hpp — implicit trust-region value iteration for offline RL
// (seed 002, "implicit trust region" appendix), exact on a tabular MDP with S x A rewards r, a
// behaviour policy pi_beta (positive), coefficients alpha > 0 and tau in [0, 1):
//
// modified BRAC-VI (3a-3b), with l_{k+1} = log(pi_{k+1} / pi_beta):
//   pi_{k+1} = argmax_pi <pi, Q_k - alpha log(pi / pi_beta)>  =>  pi_{k+1} ∝ pi_beta e^{Q_k/alpha}
//   Q_{k+1}  = r + tau alpha l_{k+1} + gamma P <pi_{k+1}, Q_k - alpha l_{k+1}>
// trust-region form (Theorem 1, 2a-2b), with Q'_k = Q_k - tau alpha log(pi_k / pi_beta):
//   pi_{k+1} = argmax <pi, Q'_k> - tau alpha KL(pi || pi_k) - (1 - tau) alpha KL(pi || pi_beta)
//            ∝ pi_k^tau pi_beta^{1-tau} exp(Q'_k / alpha)
//   Q'_{k+1} = r + gamma P (<pi_{k+1}, Q'_k> - tau alpha KL(pi_{k+1} || pi_k)
//                           - (1 - tau) alpha KL(pi_{k+1} || pi_beta))
// Theorem 1: both produce the same policies. Corollary 2: as k -> inf the policies tend to the
// soft-optimal policy of the MDP with reward r_hat = r + lambda log pi_beta and temperature
// lambda = alpha (1 - tau) — computed here by rkhs::tabular's soft value solver on r_hat / lambda
// (entropy weight 1; scaling the reward by 1/lambda scales Q and V by 1/lambda and leaves the
// policy unchanged). Theorem 2's bound (no approximation errors; Assumption 2: h_0 = 0, i.e.
// pi_0 uniform and Q_0 = tau alpha log pi_0 - alpha log pi_beta) comes in two forms:
//   statement  (its eq. 29)  V*_lambda(rho) - V^{pi_{k+1}}_lambda(rho) <= 2 gamma^k / (1 - gamma)
//              (1 / (1 - gamma) + sum_{j=1..k} (tau / lambda)^j) (|r_hat|_inf + lambda log |A|);
//   derivation (its eq. 33, which the proof's eq. 34 should carry)  the same with (tau / gamma)^j:
//              2 / (1 - gamma) (gamma^k / (1 - gamma) + sum_{j=1..k} gamma^{k-j} tau^j) (...).
// The derivation's form is the tighter one whenever lambda < gamma, and the statement's fails
// when lambda > gamma and tau > gamma (the policies converge at rate tau, faster than the
// statement's (gamma tau / lambda)^k allows); tested under Assumption 2 in
// tests/search/implicit_trust_vi_test.cpp.
// Policies and Q-functions are S x A matrices; softmaxes are taken with the row maximum removed.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::search {

struct ViSequence {
  std::vector<Eigen::MatrixXd> policies;  ///< pi_0, pi_1, ..., pi_K
  std::vector<Eigen::MatrixXd> q;         ///< Q_0 .. Q_K (BRAC) or Q'_0 .. Q'_K (trust form)
};

/// K steps of modified BRAC-VI from (Q_0, pi_0). Throws rkhs::Error for alpha <= 0, tau outside
/// [0, 1), shapes that are not S x A, or a behaviour policy with a zero entry.
ViSequence BracVi(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                  const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha, double tau,
                  const Eigen::Ref<const Eigen::MatrixXd>& q0,
                  const Eigen::Ref<const Eigen::MatrixXd>& pi0, int iterations);
/// K steps of the trust-region form from (Q'_0, pi_0).
ViSequence TrustRegionVi(const tabular::TabularMdp& mdp,
                         const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                         const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha,
                         double tau, const Eigen::Ref<const Eigen::MatrixXd>& q0_prime,
                         const Eigen::Ref<const Eigen::MatrixXd>& pi0, int iterations);

/// Corollary 2's limit: the soft-optimal policy of r_hat at temperature lambda.
struct SoftOptimum {
  Eigen::MatrixXd policy;  ///< S x A
  Eigen::MatrixXd q;       ///< S x A, Q*_lambda (reward units)
  Eigen::VectorXd v;       ///< S, V*_lambda = lambda log sum_a exp(Q*/lambda)
  double value = 0.0;      ///< mu0 . V*_lambda
};
SoftOptimum ImplicitTrustViLimit(const tabular::TabularMdp& mdp,
                                 const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                                 const Eigen::Ref<const Eigen::MatrixXd>& behaviour, double alpha,
                                 double tau);

/// mu0 . V^pi_lambda for reward `rewards` (S x A) and temperature lambda >= 0: the
/// entropy-regularized return of pi, V = (I - gamma P_pi)^{-1} sum_a pi (r - lambda log pi).
double SoftReturn(const tabular::TabularMdp& mdp, const Eigen::Ref<const Eigen::MatrixXd>& rewards,
                  const Eigen::Ref<const Eigen::MatrixXd>& pi, double lambda);

/// The two forms of Theorem 2's bound (file comment).
enum class Theorem2Form { kStatement, kDerivation };
constexpr auto EnumNamesOf(Theorem2Form) {
  return base::EnumTable<Theorem2Form, 2>{
      "Theorem 2 form",
      {{{Theorem2Form::kStatement, "statement"}, {Theorem2Form::kDerivation, "derivation"}}}};
}

/// Theorem 2's right-hand side at step k (the bound on V*_lambda - V^{pi_{k+1}}_lambda), in
/// the statement's form (tau / lambda)^j by default, or the derivation's (tau / gamma)^j.
double Theorem2Bound(double gamma, int k, double alpha, double tau, double r_hat_max,
                     int num_actions, Theorem2Form form = Theorem2Form::kStatement);

/// An empirical MDP from `transitions` i.i.d. samples (s, a) ~ d^{pi_beta}(s) pi_beta(a|s),
/// s' ~ P(.|s, a), r = r(s, a), drawn from StreamSeed(seed, kOfflineData, 0): P_hat the
/// counts' frequencies, r_hat the observed reward; an unvisited (s, a) loops on s with reward
/// `unseen_reward` (pessimism). The estimated behaviour policy is (n(s,a) + smoothing) /
/// (n(s) + A smoothing) (uniform on unvisited states).
struct OfflineMdp {
  tabular::TabularMdp mdp;
  Eigen::MatrixXd behaviour;  ///< the estimated pi_beta
  Eigen::MatrixXd counts;     ///< n(s, a)
  double coverage = 0.0;      ///< fraction of (s, a) visited
};
OfflineMdp SampleOfflineMdp(const tabular::TabularMdp& truth,
                            const Eigen::Ref<const Eigen::MatrixXd>& behaviour, int transitions,
                            double smoothing, double unseen_reward, std::uint64_t seed);

/// The row-wise softmax of logits (row maximum removed).
Eigen::MatrixXd RowSoftmax(const Eigen::Ref<const Eigen::MatrixXd>& logits);

}  // namespace rkhs::search
