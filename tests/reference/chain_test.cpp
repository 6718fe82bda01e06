// The chain reference problem against independent references: its Bellman equation evaluated by
// a different quadrature (composite Simpson on 10x finer points), Monte-Carlo rollouts of the
// d-dimensional chain itself (which also checks the exact reduction to one dimension), and its
// own halved-grid discretization estimate.
#include "rkhs/reference/chain.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::reference {
namespace {

double Phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

// gamma E[V(s') | x, a] in 1-D with V(y) = sum_b pi_b q(y, b): the clipped atoms exactly, the
// interior by composite Simpson on `points` (odd) points: independent of the solver's trapezoid
// nodes and weights.
double ExpectedNextValue(const ChainProblem& p, double x, int a, int points) {
  const auto& o = p.options();
  const double mu = x + o.shift * (a - (o.num_actions - 1) / 2.0);
  auto v = [&](double y) {
    double s = 0.0;
    for (int b = 0; b < o.num_actions; ++b) s += p.action_probs()(b) * p.OneDimQ(y, b);
    return s;
  };
  const double h = 1.0 / (points - 1);
  double integral = 0.0;
  for (int j = 0; j < points; ++j) {
    const double y = j * h;
    const double w = (j == 0 || j == points - 1) ? 1.0 : (j % 2 == 1 ? 4.0 : 2.0);
    const double z = (y - mu) / o.noise;
    integral += w * v(y) * std::exp(-0.5 * z * z) / (o.noise * std::sqrt(2.0 * M_PI));
  }
  integral *= h / 3.0;
  return o.gamma *
         (Phi(-mu / o.noise) * v(0.0) + (1.0 - Phi((1.0 - mu) / o.noise)) * v(1.0) + integral);
}

double MaxBellmanResidual(const ChainProblem& p) {
  double worst = 0.0;
  for (int i = 0; i <= 100; ++i) {
    const double x = i / 100.0;
    for (int a = 0; a < p.num_actions(); ++a) {
      const double r = p.OneDimQ(x, a) - p.Rho(x, a) - ExpectedNextValue(p, x, a, 20001);
      worst = std::max(worst, std::abs(r));
    }
  }
  return worst;
}

TEST(ChainProblem, SatisfiesItsBellmanEquationToDiscretizationAccuracy) {
  for (ChainReward reward : {ChainReward::kSmooth, ChainReward::kSobolev}) {
    ChainOptions o;
    o.reward = reward;
    const ChainProblem p(o);
    const double residual = MaxBellmanResidual(p);
    std::printf("%s: max Bellman residual %.2e, halved-grid estimate %.2e\n",
                std::string(base::EnumName(reward)).c_str(), residual, p.DiscretizationError());
    // The trapezoid rule on 2001 nodes is O(h^2) = O(2.5e-7) relative to the O(1) values, and
    // Simpson on 20001 points is far more accurate: the residual is the solver's discretization
    // error, bounded by its halved-grid estimate (which is ~3x the fine error) and by 1e-5,
    // two orders below the smallest errors the sample-complexity sweeps measure (~1e-3).
    EXPECT_LT(residual, 1e-5) << base::EnumName(reward);
    EXPECT_LT(residual, std::max(p.DiscretizationError(), 1e-9)) << base::EnumName(reward);
    EXPECT_LT(p.DiscretizationError(), 1e-5) << base::EnumName(reward);
    EXPECT_GT(p.DiscretizationError(), 0.0);
  }
}

TEST(ChainProblem, CoarseGridsHaveLargerBellmanResiduals) {
  // The check above can fail: a coarse solve (33 nodes, h = 1/32) violates the Bellman equation
  // by far more than the 2001-node one.
  ChainOptions o;
  o.nodes = 33;
  const ChainProblem coarse(o);
  EXPECT_GT(MaxBellmanResidual(coarse), 1e-4);
}

TEST(ChainProblem, AgreesWithMonteCarloRolloutsInTwoDimensions) {
  ChainOptions o;
  o.dim = 2;
  o.reward = ChainReward::kSobolev;
  const ChainProblem p(o);
  std::mt19937_64 rng = base::MakeGenerator(7);
  const Eigen::MatrixXd starts{{0.1, 0.8}, {0.5, 0.5}, {0.95, 0.3}};
  const Eigen::MatrixXd q = p.Q(starts);
  const int rollouts = 20000, horizon = 250;  // gamma^250 = 4e-12: truncation negligible
  for (Eigen::Index i = 0; i < starts.rows(); ++i) {
    const int a0 = static_cast<int>(i) % p.num_actions();
    double sum = 0.0, sum2 = 0.0;
    for (int k = 0; k < rollouts; ++k) {
      Eigen::VectorXd s = starts.row(i).transpose();
      int a = a0;
      double ret = 0.0, discount = 1.0;
      for (int t = 0; t < horizon; ++t) {
        ret += discount * p.Reward(s, a);
        discount *= p.gamma();
        s = p.Step(s, a, rng);
        a = base::SampleIndex(p.action_probs(), rng);
      }
      sum += ret;
      sum2 += ret * ret;
    }
    const double mean = sum / rollouts;
    const double se = std::sqrt((sum2 / rollouts - mean * mean) / rollouts);
    // 4 standard errors: a false failure has probability ~6e-5 per point (fixed seed anyway).
    EXPECT_NEAR(mean, q(i, a0), 4.0 * se) << "start " << i << " se " << se;
  }
}

TEST(ChainProblem, SamplesFollowTheSamplingDistributionAndRefusesBadStates) {
  ChainOptions o;
  o.dim = 2;
  const ChainProblem p(o);
  std::mt19937_64 rng = base::MakeGenerator(3);
  const base::Transitions t = p.Sample(20000, rng);
  t.Validate();
  // Uniform states: mean 1/2, within 5 standard errors sqrt(1/12/n) = 0.002.
  EXPECT_NEAR(t.states.mean(), 0.5, 5 * std::sqrt(1.0 / 12 / 40000));
  // pi(a) = (a + 1) / 6: action 2 has probability 1/2.
  EXPECT_NEAR((t.actions.array() == 2).cast<double>().mean(), 0.5, 5 * std::sqrt(0.25 / 20000));
  EXPECT_DOUBLE_EQ(t.rewards(0), p.Reward(t.states.row(0).transpose(), t.actions(0)));
  EXPECT_THROW(p.Q(Eigen::MatrixXd::Constant(1, 2, 1.5)), Error);
  EXPECT_THROW(p.Q(Eigen::MatrixXd::Constant(1, 3, 0.5)), Error);
  o.nodes = 100;  // even: refused
  EXPECT_THROW(ChainProblem{o}, Error);
}

}  // namespace
}  // namespace rkhs::reference
