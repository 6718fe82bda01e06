// Implicit trust-region VI (rkhs/search/implicit_trust_vi.hpp): Theorem 1 (BRAC-VI and the
// trust-region form give the same policies), Corollary 2 (both converge to the soft-optimal
// policy of r + lambda log pi_beta at temperature lambda = alpha (1 - tau), the reference being
// rkhs::tabular's soft value solver), Theorem 2's bound (both forms, under its Assumption 2)
// against the exact suboptimality, and the offline empirical MDP.
#include <gtest/gtest.h>

#include <cmath>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/search/implicit_trust_vi.hpp"

namespace rkhs::search {
namespace implicit_trust_vi_test {

struct ViSetup {
  tabular::TabularMdp mdp;
  Eigen::MatrixXd r, beta, pi0, q0;
};

ViSetup MakeSetup(std::uint64_t seed, double gamma) {
  ViSetup s{tabular::Garnet(15, 4, 3, seed, gamma), {}, {}, {}, {}};
  s.r = s.mdp.Rewards();
  auto rng = base::MakeGenerator(seed + 50);
  s.beta = RowSoftmax(StandardNormals(15, 4, rng));
  s.pi0 = RowSoftmax(StandardNormals(15, 4, rng));
  s.q0 = StandardNormals(15, 4, rng);
  return s;
}

double MaxGap(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).cwiseAbs().maxCoeff();
}

TEST(ImplicitTrustVi, Theorem1SamePolicySequence) {
  for (std::uint64_t seed : {0, 1, 2}) {
    for (double tau : {0.0, 0.1, 0.5, 0.9}) {
      const ViSetup s = MakeSetup(seed, 0.9);
      const double alpha = 0.7;
      const ViSequence brac = BracVi(s.mdp, s.r, s.beta, alpha, tau, s.q0, s.pi0, 200);
      // Q'_0 = Q_0 - tau alpha log(pi_0 / pi_beta).
      const Eigen::MatrixXd q0p =
          s.q0 - tau * alpha * (s.pi0.array().log() - s.beta.array().log()).matrix();
      const ViSequence trust = TrustRegionVi(s.mdp, s.r, s.beta, alpha, tau, q0p, s.pi0, 200);
      double worst = 0.0, worst_q = 0.0;
      for (std::size_t k = 0; k < brac.policies.size(); ++k) {
        worst = std::max(worst, MaxGap(brac.policies[k], trust.policies[k]));
        // The iterates are related by Q'_k = Q_k - tau alpha log(pi_k / pi_beta).
        const Eigen::MatrixXd expect =
            brac.q[k] -
            tau * alpha * (brac.policies[k].array().log() - s.beta.array().log()).matrix();
        worst_q = std::max(worst_q, MaxGap(expect, trust.q[k]));
      }
      // Identical in exact arithmetic; the two forms round differently, |Q| <= ~20 here, so
      // differences of a few 1e-14 on Q and below on the probabilities.
      EXPECT_LE(worst, 1e-10) << "seed " << seed << " tau " << tau;
      EXPECT_LE(worst_q, 1e-9) << "seed " << seed << " tau " << tau;
    }
  }
}

TEST(ImplicitTrustVi, Corollary2ConvergesToTheSoftOptimalPolicy) {
  for (double tau : {0.0, 0.3, 0.7}) {
    const ViSetup s = MakeSetup(3, 0.9);
    const double alpha = 0.5;
    const SoftOptimum limit = ImplicitTrustViLimit(s.mdp, s.r, s.beta, alpha, tau);
    // Convergence is geometric at rate max(gamma, tau) (Lemma 3): 600 iterations at 0.9
    // contract the initial error by 0.9^600 ~ 1e-27, so the policy gap is round-off.
    const ViSequence brac = BracVi(s.mdp, s.r, s.beta, alpha, tau, s.q0, s.pi0, 600);
    EXPECT_LE(MaxGap(brac.policies.back(), limit.policy), 1e-10) << "tau " << tau;
    // The limit is a fixed point of soft VI with r_hat and lambda: check its Bellman equation
    // directly (independent of the tabular solver's own test).
    const double lambda = alpha * (1.0 - tau);
    const Eigen::MatrixXd r_hat = s.r + lambda * s.beta.array().log().matrix();
    Eigen::VectorXd v(15);
    for (int st = 0; st < 15; ++st) {
      const double m = limit.q.row(st).maxCoeff();
      v(st) = m + lambda * std::log((((limit.q.row(st).array() - m) / lambda).exp()).sum());
    }
    const Eigen::VectorXd pv = s.mdp.transitions * v;
    double residual = 0.0;
    for (int st = 0; st < 15; ++st)
      for (int a = 0; a < 4; ++a)
        residual =
            std::max(residual, std::abs(r_hat(st, a) + 0.9 * pv(st * 4 + a) - limit.q(st, a)));
    EXPECT_LE(residual, 1e-9);
    // Theorem 2 (informative only for tau < lambda; it must hold either way):
    // V*_lambda - V^{pi_{k+1}}_lambda on r_hat is below the bound at every k.
    const double r_hat_max = r_hat.cwiseAbs().maxCoeff();
    for (int k = 1; k < 60; k += 7) {
      const double gap = limit.value - SoftReturn(s.mdp, r_hat, brac.policies[k + 1], lambda);
      EXPECT_GE(gap, -1e-9);
      EXPECT_LE(gap, Theorem2Bound(0.9, k, alpha, tau, r_hat_max, 4) + 1e-9) << k;
    }
  }
}

// Theorem 2 under its own Assumption 2 (h_0 = 0: pi_0 uniform, Q_0 = tau alpha log pi_0 -
// alpha log pi_beta; the Corollary-2 test above starts from a random Q_0, outside it) against
// the exact suboptimality V*_lambda - V^{pi_{k+1}}_lambda on r_hat. Two forms (header): the
// statement's sum (tau / lambda)^j and the derivation's (eq. 33) sum (tau / gamma)^j. With
// lambda < gamma both hold and the derivation's is the smaller; with lambda > gamma and tau >
// gamma (gamma 0.3, tau 0.9, lambda 1) the statement's is violated at some k (the policies
// converge at rate tau, its right-hand side at gamma tau / lambda) while the derivation's holds.
// The slack 1e-9 covers the reference: the limit by policy iteration to 1e-12 and exact policy
// evaluation; a violation is counted only where the gap exceeds the bound by 10% and 1e-6.
TEST(ImplicitTrustVi, Theorem2UnderAssumption2TheDerivationsBoundHolds) {
  struct Case {
    double gamma, alpha, tau;
    bool statement_holds;
  };
  for (const Case c :
       {Case{0.9, 0.5, 0.3, true}, Case{0.9, 0.2, 0.7, true}, Case{0.3, 10.0, 0.9, false}}) {
    for (std::uint64_t seed : {0, 1}) {
      const ViSetup s = MakeSetup(seed, c.gamma);
      const double lambda = c.alpha * (1.0 - c.tau);
      const Eigen::MatrixXd pi0 = Eigen::MatrixXd::Constant(15, 4, 0.25);
      const Eigen::MatrixXd q0 =
          c.tau * c.alpha * pi0.array().log().matrix() - c.alpha * s.beta.array().log().matrix();
      const ViSequence brac = BracVi(s.mdp, s.r, s.beta, c.alpha, c.tau, q0, pi0, 60);
      // Assumption 2 makes pi_1 = argmax <pi, h_0> + lambda H(pi) the uniform policy.
      EXPECT_LE(MaxGap(brac.policies[1], pi0), 1e-12);
      const SoftOptimum limit = ImplicitTrustViLimit(s.mdp, s.r, s.beta, c.alpha, c.tau);
      const Eigen::MatrixXd r_hat = s.r + lambda * s.beta.array().log().matrix();
      const double r_hat_max = r_hat.cwiseAbs().maxCoeff();
      bool statement_violated = false;
      for (int k = 1; k < 60; ++k) {
        const double gap = limit.value - SoftReturn(s.mdp, r_hat, brac.policies[k + 1], lambda);
        const double derivation =
            Theorem2Bound(c.gamma, k, c.alpha, c.tau, r_hat_max, 4, Theorem2Form::kDerivation);
        const double statement = Theorem2Bound(c.gamma, k, c.alpha, c.tau, r_hat_max, 4);
        EXPECT_GE(gap, -1e-9);
        EXPECT_LE(gap, derivation + 1e-9) << "gamma " << c.gamma << " tau " << c.tau << " k " << k;
        if (c.statement_holds) {
          EXPECT_LE(gap, statement + 1e-9) << "gamma " << c.gamma << " tau " << c.tau << " k " << k;
          EXPECT_LE(derivation, statement * (1.0 + 1e-12)) << "lambda < gamma: the smaller";
        }
        if (gap > 1.1 * statement && gap > 1e-6) statement_violated = true;
      }
      EXPECT_EQ(statement_violated, !c.statement_holds) << "gamma " << c.gamma << " tau " << c.tau;
    }
  }
  // tau = 0: both forms are 2 gamma^k / (1 - gamma)^2 (|r_hat| + lambda log |A|).
  EXPECT_NEAR(Theorem2Bound(0.9, 5, 1.0, 0.0, 1.0, 4, Theorem2Form::kDerivation),
              2.0 * std::pow(0.9, 5) / 0.01 * (1.0 + std::log(4.0)), 1e-12);
  EXPECT_NEAR(Theorem2Bound(0.9, 5, 1.0, 0.0, 1.0, 4),
              Theorem2Bound(0.9, 5, 1.0, 0.0, 1.0, 4, Theorem2Form::kDerivation), 1e-12);
}

TEST(ImplicitTrustVi, OfflineMdpMatchesTheTruthWithManySamples) {
  // 2e5 transitions on 15 x 4 pairs: each pair ~ 3e3 samples, frequencies within ~ 3 / sqrt(3e3)
  // ~ 0.05 of the true probabilities (a loose 0.1 with the rarer pairs).
  const ViSetup s = MakeSetup(4, 0.9);
  const OfflineMdp off = SampleOfflineMdp(s.mdp, s.beta, 200000, 0.1, 0.0, 7);
  EXPECT_EQ(off.coverage, 1.0);
  const Eigen::MatrixXd p_true = Eigen::MatrixXd(s.mdp.transitions);
  const Eigen::MatrixXd p_hat = Eigen::MatrixXd(off.mdp.transitions);
  EXPECT_LE((p_true - p_hat).cwiseAbs().maxCoeff(), 0.1);
  EXPECT_LE((off.behaviour - s.beta).cwiseAbs().maxCoeff(), 0.05);
  EXPECT_EQ(off.mdp.Rewards(), s.r);
  // Few samples: unvisited pairs loop on their state with the unseen reward.
  const OfflineMdp few = SampleOfflineMdp(s.mdp, s.beta, 20, 0.1, -1.0, 7);
  EXPECT_LT(few.coverage, 1.0);
  for (int st = 0; st < 15; ++st)
    for (int a = 0; a < 4; ++a)
      if (few.counts(st, a) == 0) {
        EXPECT_EQ(few.mdp.Rewards()(st, a), -1.0);
        EXPECT_EQ(few.mdp.transitions.coeff(st * 4 + a, st), 1.0);
      }
}

TEST(ImplicitTrustVi, BadInputIsRefused) {
  const ViSetup s = MakeSetup(0, 0.9);
  EXPECT_THROW(BracVi(s.mdp, s.r, s.beta, 0.0, 0.1, s.q0, s.pi0, 1), Error);
  EXPECT_THROW(BracVi(s.mdp, s.r, s.beta, 1.0, 1.0, s.q0, s.pi0, 1), Error);
  Eigen::MatrixXd b = s.beta;
  b(0, 0) += b(0, 1);
  b(0, 1) = 0.0;
  EXPECT_THROW(BracVi(s.mdp, s.r, b, 1.0, 0.1, s.q0, s.pi0, 1), Error);
}

}  // namespace implicit_trust_vi_test
}  // namespace rkhs::search
