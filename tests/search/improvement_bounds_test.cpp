// The improvement bounds (rkhs/search/improvement_bounds.hpp) on random Garnet MDPs and random
// policy pairs: the performance-difference identity against two exact policy evaluations, and
// every lower bound below the true improvement.
#include <gtest/gtest.h>

#include <cmath>

#include "rkhs/base/random.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/search/implicit_trust_vi.hpp"
#include "rkhs/search/improvement_bounds.hpp"

namespace rkhs::search {
namespace improvement_bounds_test {

Eigen::MatrixXd RandomPolicy(int s, int a, double scale, std::mt19937_64& rng) {
  return RowSoftmax(scale * StandardNormals(s, a, rng));
}

TEST(ImprovementBounds, PerformanceDifferenceIdentityAndBoundsOnRandomPairs) {
  int pairs = 0;
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    for (double gamma : {0.5, 0.9, 0.99}) {
      const tabular::TabularMdp mdp = tabular::Garnet(12, 3, 3, seed, gamma);
      auto rng = base::MakeGenerator(100 + seed);
      for (int t = 0; t < 10; ++t) {
        const Eigen::MatrixXd old_pi = RandomPolicy(12, 3, 1.0, rng);
        // Pairs from near (step 0.01) to far (step 3) in logit space.
        const double step = std::pow(10.0, -2.0 + 2.5 * t / 9.0);
        const Eigen::MatrixXd new_pi =
            RowSoftmax(old_pi.array().log().matrix() + step * StandardNormals(12, 3, rng));
        const ImprovementBounds b = EvaluateImprovementBounds(mdp, old_pi, new_pi);
        // Two LU solves of (I - gamma P_pi) with cond <= (1+gamma)/(1-gamma) <= 200 and |V| <=
        // 1/(1-gamma) = 100: round-off ~ 1e-16 * 200 * 100 = 2e-12 on each return.
        EXPECT_NEAR(b.pdl_improvement, b.true_improvement, 1e-10);
        // The bounds hold with no slack needed beyond round-off (1e-10).
        EXPECT_LE(b.cpo, b.true_improvement + 1e-10) << seed << " " << gamma << " " << t;
        EXPECT_LE(b.uspi, b.true_improvement + 1e-10);
        EXPECT_LE(b.trpo, b.true_improvement + 1e-10);
        EXPECT_LE(b.cpi, b.true_improvement + 1e-10);
        // Ordering that follows from E_d' TV <= max TV <= alpha*.
        EXPECT_GE(b.cpo, b.uspi - 1e-12);
        EXPECT_GE(b.uspi, b.cpi - 1e-12);
        // Pinsker: TV <= sqrt(KL / 2) state by state, so USPI >= TRPO.
        EXPECT_GE(b.uspi, b.trpo - 1e-12);
        ++pairs;
      }
    }
  }
  EXPECT_EQ(pairs, 180);
}

// CPI's guarantee (Kakade & Langford 2002, Corollary 4.2): the conservative step
// (1 - alpha) pi' + alpha pi with alpha = (1 - gamma) AA / (4 R) improves J by at least
// AA^2 / (8 R (1 - gamma)), never violated, on random targets and on the greedy one.
TEST(ImprovementBounds, CpiGuaranteeIsNeverViolatedOnRandomMdpsAndTargets) {
  int stepped = 0, pairs = 0;
  for (std::uint64_t seed = 0; seed < 6; ++seed) {
    for (double gamma : {0.5, 0.9, 0.99}) {
      tabular::TabularMdp mdp = tabular::Garnet(12, 3, 3, seed, gamma);
      // Shifted rewards (K&L assume [0, R]): the guarantee uses the range only.
      if (seed % 2 == 1) mdp.theta.array() -= 0.7;
      auto rng = base::MakeGenerator(200 + seed);
      for (int t = 0; t < 10; ++t) {
        const Eigen::MatrixXd old_pi = RandomPolicy(12, 3, 1.0, rng);
        Eigen::MatrixXd target;
        if (t == 0) {
          // The greedy policy of A' (CPI's usual target): the largest policy advantage.
          const tabular::PolicyValues v = tabular::EvaluatePolicy(mdp, old_pi);
          target = Eigen::MatrixXd::Zero(12, 3);
          for (int s = 0; s < 12; ++s) {
            Eigen::Index a;
            v.q.row(s).maxCoeff(&a);
            target(s, a) = 1.0;
          }
        } else {
          const double step = std::pow(10.0, -2.0 + 2.5 * t / 9.0);
          target = RowSoftmax(old_pi.array().log().matrix() + step * StandardNormals(12, 3, rng));
        }
        const ImprovementBounds b = EvaluateImprovementBounds(mdp, old_pi, target);
        ++pairs;
        // AA = (1 - gamma)^2 L, R the reward range.
        EXPECT_NEAR(b.cpi_policy_advantage, (1 - gamma) * (1 - gamma) * b.surrogate, 1e-14);
        const Eigen::MatrixXd r = mdp.Rewards();
        EXPECT_DOUBLE_EQ(b.reward_range, r.maxCoeff() - r.minCoeff());
        if (b.cpi_policy_advantage <= 0.0) {
          EXPECT_EQ(b.cpi_step_alpha, 0.0);
          EXPECT_EQ(b.cpi_guarantee, 0.0);
          continue;
        }
        ++stepped;
        // |Abar| <= R / (1 - gamma), so AA <= R and alpha <= (1 - gamma) / 4.
        EXPECT_LE(b.cpi_step_alpha, (1 - gamma) / 4 + 1e-15);
        EXPECT_NEAR(b.cpi_guarantee,
                    std::pow(1 - gamma, 3) * b.surrogate * b.surrogate / (8 * b.reward_range),
                    1e-12 * b.cpi_guarantee);
        // Never violated: the same round-off allowance (1e-10) as the pair bounds.
        EXPECT_GT(b.cpi_guarantee, 0.0);
        EXPECT_LE(b.cpi_guarantee, b.cpi_step_improvement + 1e-10)
            << seed << " " << gamma << " " << t;
        // The step's own pair bound (CPI above, alpha* <= alpha) is at least the guarantee:
        // L_alpha - 2 gamma alpha^2 |Abar|_inf / (1 - gamma)^2 >= (2 - gamma) x the guarantee.
        const Eigen::MatrixXd mixture =
            (1 - b.cpi_step_alpha) * old_pi + b.cpi_step_alpha * target;
        const ImprovementBounds m = EvaluateImprovementBounds(mdp, old_pi, mixture);
        EXPECT_NEAR(m.true_improvement, b.cpi_step_improvement, 1e-12);
        EXPECT_GE(m.cpi, b.cpi_guarantee - 1e-12);
        EXPECT_LE(m.cpi, m.true_improvement + 1e-10);
      }
    }
  }
  EXPECT_EQ(pairs, 180);
  EXPECT_GE(stepped, 18);  // at least the greedy targets, whose AA > 0 unless pi' is optimal
}

TEST(ImprovementBounds, IdenticalPoliciesGiveZero) {
  const tabular::TabularMdp mdp = tabular::Garnet(5, 2, 2, 1, 0.9);
  const Eigen::MatrixXd pi = Eigen::MatrixXd::Constant(5, 2, 0.5);
  const ImprovementBounds b = EvaluateImprovementBounds(mdp, pi, pi);
  EXPECT_NEAR(b.true_improvement, 0.0, 1e-12);
  EXPECT_NEAR(b.cpo, 0.0, 1e-12);
  EXPECT_EQ(b.max_tv, 0.0);
  EXPECT_NEAR(b.max_kl, 0.0, 1e-15);
  // AA = 0 up to round-off (|L| ~ 1e-16): the guarantee, quadratic in L, is ~1e-32.
  EXPECT_LE(b.cpi_guarantee, 1e-28);
}

TEST(ImprovementBounds, KakadeTwoStateByHand) {
  // Kakade's MDP, gamma 0.9, mu0 = (1/2, 1/2); old policy stays everywhere (V = (10, 20)), new
  // policy moves from state 0. V_new(0) = 0 + 0.9 * 20 = 18: J_new - J_old = (18 - 10) / 2 = 4.
  const tabular::TabularMdp mdp = tabular::KakadeTwoStateMdp(0.9, 0.5);
  Eigen::MatrixXd old_pi(2, 2), new_pi(2, 2);
  old_pi << 1, 0, 1, 0;
  new_pi << 0, 1, 1, 0;
  const ImprovementBounds b = EvaluateImprovementBounds(mdp, old_pi, new_pi);
  EXPECT_NEAR(b.true_improvement, 4.0, 1e-12);
  EXPECT_NEAR(b.pdl_improvement, 4.0, 1e-12);
  EXPECT_TRUE(std::isinf(b.max_kl));  // pi' has a zero where pi does not
  EXPECT_EQ(b.alpha_cpi, 1.0);
  // CPI toward the new policy: Abar = (A'(0, move), 0) = (8, 0); d'(0) = (1 - gamma)(1/2)
  // / (1 - gamma) = 1/2 (pi' stays), so L = 4 / (1 - gamma) = 40 and AA = (1 - gamma)^2 L = 0.4;
  // R = 2 (rewards 0 .. 2 as V = (10, 20) = r / (1 - gamma)): alpha = 0.1 x 0.4 / 8 = 0.005,
  // guarantee = 0.16 / (8 x 2 x 0.1) = 0.1.
  EXPECT_NEAR(b.surrogate, 40.0, 1e-10);
  EXPECT_NEAR(b.cpi_policy_advantage, 0.4, 1e-12);
  EXPECT_DOUBLE_EQ(b.reward_range, 2.0);
  EXPECT_NEAR(b.cpi_step_alpha, 0.005, 1e-14);
  EXPECT_NEAR(b.cpi_guarantee, 0.1, 1e-12);
  EXPECT_GE(b.cpi_step_improvement, b.cpi_guarantee);
}

}  // namespace improvement_bounds_test
}  // namespace rkhs::search
