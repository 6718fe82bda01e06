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
namespace {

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

TEST(ImprovementBounds, IdenticalPoliciesGiveZero) {
  const tabular::TabularMdp mdp = tabular::Garnet(5, 2, 2, 1, 0.9);
  const Eigen::MatrixXd pi = Eigen::MatrixXd::Constant(5, 2, 0.5);
  const ImprovementBounds b = EvaluateImprovementBounds(mdp, pi, pi);
  EXPECT_NEAR(b.true_improvement, 0.0, 1e-12);
  EXPECT_NEAR(b.cpo, 0.0, 1e-12);
  EXPECT_EQ(b.max_tv, 0.0);
  EXPECT_NEAR(b.max_kl, 0.0, 1e-15);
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
}

}  // namespace
}  // namespace rkhs::search
