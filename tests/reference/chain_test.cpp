// The chain reference problem against independent references: its Bellman equation evaluated by
// a different quadrature (composite Simpson on 10x finer points), Monte-Carlo rollouts of the
// d-dimensional chain itself (which also checks the exact reduction to one dimension), and its
// own halved-grid discretization estimate; the kinked chain (a state-dependent policy, two
// actions, gamma 0.9, the reward |x - c_a|) against the same quadrature and rollouts, and its
// finite version against the Nystrom solve on the same nodes.
#include "rkhs/reference/chain.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/reference/kinked_chain.hpp"
#include "testing/errors.hpp"

namespace rkhs::reference {
namespace chain_test {

double Phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

// E[V(s') | x, a] in 1-D for V given at `points` (odd) uniform points y_j: the clipped atoms
// exactly, the interior by composite Simpson: independent of the solver's trapezoid nodes and
// weights.
double SimpsonNextValue(const ChainOptions& o, double x, int a, const Eigen::VectorXd& v) {
  const Eigen::Index points = v.size();
  const double mu = x + o.shift * (a - (o.num_actions - 1) / 2.0);
  const double h = 1.0 / (points - 1);
  double integral = 0.0;
  for (Eigen::Index j = 0; j < points; ++j) {
    const double w = (j == 0 || j == points - 1) ? 1.0 : (j % 2 == 1 ? 4.0 : 2.0);
    const double z = (j * h - mu) / o.noise;
    integral += w * v(j) * std::exp(-0.5 * z * z) / (o.noise * std::sqrt(2.0 * M_PI));
  }
  integral *= h / 3.0;
  return Phi(-mu / o.noise) * v(0) + (1.0 - Phi((1.0 - mu) / o.noise)) * v(points - 1) + integral;
}

// gamma E[V(s') | x, a] with V(y) = sum_b pi_b q(y, b) of the fixed policy.
double ExpectedNextValue(const ChainProblem& p, double x, int a, int points) {
  const auto& o = p.options();
  Eigen::VectorXd v = Eigen::VectorXd::Zero(points);
  for (int j = 0; j < points; ++j)
    for (int b = 0; b < o.num_actions; ++b)
      v(j) += p.action_probs()(b) * p.OneDimQ(j / (points - 1.0), b);
  return o.gamma * SimpsonNextValue(o, x, a, v);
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

// The chain problem of the default options with reward `reward`.
ChainProblem ProblemWithReward(ChainReward reward) {
  ChainOptions o;
  o.reward = reward;
  return ChainProblem(o);
}

// A max Bellman residual of a solve and its halved-grid estimate of the discretization error
// (printed): the residual below 1e-5 and below the estimate (floored at 1e-9), the estimate > 0.
void ExpectResidualWithinTheHalvedGridEstimate(ChainReward reward, double residual,
                                               double estimate) {
  std::printf("%s: max Bellman residual %.2e, halved-grid estimate %.2e\n",
              std::string(base::EnumName(reward)).c_str(), residual, estimate);
  EXPECT_LT(residual, 1e-5) << base::EnumName(reward);
  EXPECT_LT(residual, std::max(estimate, 1e-9)) << base::EnumName(reward);
  EXPECT_GT(estimate, 0.0);
}

TEST(ChainProblem, SatisfiesItsBellmanEquationToDiscretizationAccuracy) {
  for (ChainReward reward : {ChainReward::kSmooth, ChainReward::kSobolev}) {
    const ChainProblem p = ProblemWithReward(reward);
    const double residual = MaxBellmanResidual(p);
    // The trapezoid rule on 2001 nodes is O(h^2) = O(2.5e-7) relative to the O(1) values, and
    // Simpson on 20001 points is far more accurate: the residual is the solver's discretization
    // error, bounded by its halved-grid estimate (which is ~3x the fine error) and by 1e-5,
    // two orders below the smallest errors the sample-complexity sweeps measure (~1e-3).
    ExpectResidualWithinTheHalvedGridEstimate(reward, residual, p.DiscretizationError());
    EXPECT_LT(p.DiscretizationError(), 1e-5) << base::EnumName(reward);
  }
}

// Seed 004's Sobolev rate n^{-s/(2s+d)} takes s from Q^pi, not from the kernel. The chain's
// Q^pi = rho + gamma g_a with g_a C^infinity (a Gaussian convolution), so s is rho's: |x - c|^q
// is in H^s exactly for s < q + 1/2 (its Fourier transform decays like |w|^{-q-1}), s = q + 1/2
// as a supremum; the cosine reward is infinitely smooth. The default q = 2.5 gives s = 3, the
// d = 1 slope -3/7 (a Matern-3/2 kernel's order would give 2 and -0.4).
TEST(ChainProblem, QSmoothnessIsTheRewardsSobolevOrder) {
  ChainOptions o;
  o.reward = ChainReward::kSobolev;
  EXPECT_DOUBLE_EQ(ChainProblem(o).QSmoothness(), 3.0);
  o.reward_power = 1.5;
  EXPECT_DOUBLE_EQ(ChainProblem(o).QSmoothness(), 2.0);
  EXPECT_TRUE(std::isinf(ProblemWithReward(ChainReward::kSmooth).QSmoothness()));
}

TEST(ChainProblem, CoarseGridsHaveLargerBellmanResiduals) {
  // The check above can fail: a coarse solve (33 nodes, h = 1/32) violates the Bellman equation
  // by far more than the 2001-node one.
  ChainOptions o;
  o.nodes = 33;
  const ChainProblem coarse(o);
  EXPECT_GT(MaxBellmanResidual(coarse), 1e-4);
}

// The mean and standard error of `rollouts` discounted returns over `horizon` steps from
// (start, a0), each next action drawn from next_probs(next state) with `rng`.
std::pair<double, double> MonteCarloReturn(
    const ChainProblem& p, const Eigen::VectorXd& start, int a0, int rollouts, int horizon,
    std::mt19937_64& rng, const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& next_probs) {
  double sum = 0.0, sum2 = 0.0;
  for (int k = 0; k < rollouts; ++k) {
    Eigen::VectorXd s = start;
    int a = a0;
    double ret = 0.0, discount = 1.0;
    for (int t = 0; t < horizon; ++t) {
      ret += discount * p.Reward(s, a);
      discount *= p.gamma();
      s = p.Step(s, a, rng);
      a = base::SampleIndex(next_probs(s), rng);
    }
    sum += ret;
    sum2 += ret * ret;
  }
  const double mean = sum / rollouts;
  return {mean, std::sqrt((sum2 / rollouts - mean * mean) / rollouts)};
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
    const auto [mean, se] = MonteCarloReturn(
        p, starts.row(i).transpose(), a0, rollouts, horizon, rng,
        [&](const Eigen::VectorXd&) -> Eigen::VectorXd { return p.action_probs(); });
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

// ---- state-dependent policies (ChainPolicyEvaluator) ------------------------------------------

// A smooth state-dependent policy: softmax over a of 1.5 cos(3 x + 2 a).
Eigen::MatrixXd WavyPolicy(const Eigen::Ref<const Eigen::MatrixXd>& s, int A) {
  Eigen::MatrixXd p(s.rows(), A);
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    for (int a = 0; a < A; ++a) p(i, a) = std::exp(1.5 * std::cos(3.0 * s(i, 0) + 2.0 * a));
    p.row(i) /= p.row(i).sum();
  }
  return p;
}

// max over x in {0, 0.01, ..., 1} and a of |q(x, a) - rho(x, a) - gamma E[V(s') | x, a]| with
// V(y) = sum_b pi(b | y) q(y, b), the expectation by composite Simpson on 20001 points and the
// clipped atoms exactly: independent of the solver's trapezoid nodes, weights and LU.
double MaxPolicyBellmanResidual(const ChainPolicyEvaluator& ev, const ChainPolicySolution& sol,
                                const ChainPolicy& policy) {
  const ChainProblem& p = ev.problem();
  const auto& o = p.options();
  const int points = 20001;
  const Eigen::MatrixXd y = Eigen::VectorXd::LinSpaced(points, 0.0, 1.0);
  const Eigen::VectorXd v = ev.V(sol, y, policy(y));
  double worst = 0.0;
  for (int i = 0; i <= 100; ++i) {
    const double x = i / 100.0;
    const Eigen::MatrixXd q = ev.Q(sol, Eigen::MatrixXd::Constant(1, 1, x));
    for (int a = 0; a < o.num_actions; ++a)
      worst =
          std::max(worst, std::abs(q(0, a) - p.Rho(x, a) - o.gamma * SimpsonNextValue(o, x, a, v)));
  }
  return worst;
}

TEST(ChainPolicyEvaluator, SatisfiesTheBellmanEquationOfAStateDependentPolicy) {
  for (ChainReward reward : {ChainReward::kSmooth, ChainReward::kSobolev}) {
    const ChainProblem p = ProblemWithReward(reward);
    const ChainPolicyEvaluator ev(p, 2001);
    const ChainPolicy policy = [&](const Eigen::Ref<const Eigen::MatrixXd>& s) {
      return WavyPolicy(s, p.num_actions());
    };
    const ChainPolicySolution sol = ev.Evaluate(policy);
    const double residual = MaxPolicyBellmanResidual(ev, sol, policy);
    // As for the fixed policy: the trapezoid rule on 2001 nodes (O(h^2) ~ 2.5e-7 relative) is the
    // error, Simpson on 20001 points far finer; bounded by the halved-grid estimate and by 1e-5.
    ExpectResidualWithinTheHalvedGridEstimate(reward, residual, sol.discretization_error);
    // The check can fail: g_0 perturbed by 1e-3 (q by 9e-4) violates the equation by > 1e-4.
    ChainPolicySolution other = sol;
    other.g.col(0).array() += 1e-3;
    EXPECT_GT(MaxPolicyBellmanResidual(ev, other, policy), 1e-4);
  }
}

TEST(ChainPolicyEvaluator, AgreesWithTheFixedPolicySolveForAConstantPolicy) {
  ChainOptions o;
  o.reward = ChainReward::kSobolev;
  const ChainProblem p(o);
  const ChainPolicyEvaluator ev(p, o.nodes);
  const ChainPolicySolution sol =
      ev.Evaluate([&](const Eigen::Ref<const Eigen::MatrixXd>& s) { return p.Policy(s); });
  const Eigen::MatrixXd x = Eigen::VectorXd::LinSpaced(1001, 0.0, 1.0);
  // The same nodes and the same linear system up to the order of the products: round-off only.
  EXPECT_LT((ev.Q(sol, x) - p.Q(x)).cwiseAbs().maxCoeff(), 1e-11);
  EXPECT_NEAR(sol.discretization_error, p.DiscretizationError(), 1e-3 * p.DiscretizationError());
}

TEST(ChainPolicyEvaluator, AgreesWithMonteCarloRolloutsOfAStateDependentPolicy) {
  ChainOptions o;
  const ChainProblem p(o);
  const ChainPolicyEvaluator ev(p, 2001);
  const int A = p.num_actions();
  const ChainPolicy policy = [&](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return WavyPolicy(s, A);
  };
  const ChainPolicySolution sol = ev.Evaluate(policy);
  std::mt19937_64 rng = base::MakeGenerator(11);
  const int rollouts = 20000, horizon = 200;  // gamma^200 / (1 - gamma) = 7e-9: negligible
  for (const double x0 : {0.05, 0.5, 0.9}) {
    const int a0 = static_cast<int>(10 * x0) % A;
    const double q = ev.Q(sol, Eigen::MatrixXd::Constant(1, 1, x0))(0, a0);
    const auto [mean, se] = MonteCarloReturn(
        p, Eigen::VectorXd::Constant(1, x0), a0, rollouts, horizon, rng,
        [&](const Eigen::VectorXd& s) -> Eigen::VectorXd {
          return WavyPolicy(s.transpose(), A).row(0).transpose();
        });
    // 4 standard errors (fixed seed; a false failure has probability ~6e-5 per point).
    EXPECT_NEAR(mean, q, 4.0 * se) << "x0 " << x0 << " se " << se;
  }
}

TEST(ChainPolicyEvaluator, OptimalPolicyIsGreedyAndDominates) {
  ChainOptions o;
  const ChainProblem p(o);
  const ChainPolicyEvaluator ev(p, 1001);
  const ChainPolicySolution star = ev.Optimal();
  const Eigen::MatrixXd x = Eigen::VectorXd::LinSpaced(201, 0.0, 1.0);
  const Eigen::MatrixXd q_star = ev.Q(star, x);
  // V* at the nodes equals max_a Q* (policy iteration stopped at a greedy fixed point)...
  Eigen::VectorXd max_q(ev.nodes().rows());
  const Eigen::MatrixXd q_nodes = ev.Q(star, ev.nodes());
  for (Eigen::Index j = 0; j < q_nodes.rows(); ++j) max_q(j) = q_nodes.row(j).maxCoeff();
  EXPECT_LT((star.v - max_q).cwiseAbs().maxCoeff(), 1e-9);
  // ... and dominates the fixed policy's and the wavy policy's values (up to the discretization).
  const Eigen::MatrixXd v_fixed = p.Q(x) * p.action_probs();
  const ChainPolicy wavy = [&](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return WavyPolicy(s, p.num_actions());
  };
  const ChainPolicySolution sw = ev.Evaluate(wavy);
  const Eigen::VectorXd v_wavy = ev.V(sw, x, wavy(x));
  for (Eigen::Index i = 0; i < x.rows(); ++i) {
    const double v_star = q_star.row(i).maxCoeff();
    EXPECT_GE(v_star, v_fixed(i, 0) - 1e-6) << i;
    EXPECT_GE(v_star, v_wavy(i) - 1e-6) << i;
  }
}

TEST(ChainPolicyEvaluator, SamplesUnderThePolicyAndRefusesBadInput) {
  ChainOptions o;
  const ChainProblem p(o);
  const ChainPolicy policy = [&](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return WavyPolicy(s, p.num_actions());
  };
  std::mt19937_64 rng = base::MakeGenerator(5);
  const base::Transitions t = p.SampleUnder(20000, rng, policy);
  t.Validate();
  // E[1(a = 2)] = E_x pi(2 | x), within 5 standard errors.
  const Eigen::MatrixXd probs = policy(t.states);
  const double expected = probs.col(2).mean();
  EXPECT_NEAR((t.actions.array() == 2).cast<double>().mean(), expected,
              5 * std::sqrt(0.25 / 20000));
  EXPECT_LT((t.next_action_probs - policy(t.next_states)).cwiseAbs().maxCoeff(), 1e-15);
  const ChainPolicy bad = [](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return Eigen::MatrixXd::Constant(s.rows(), 3, 0.5);
  };
  EXPECT_THROW(p.SampleUnder(10, rng, bad), Error);
  const ChainPolicyEvaluator ev(p, 101);
  EXPECT_THROW(ev.Evaluate(bad), Error);
  EXPECT_THROW(ChainPolicyEvaluator(p, 100), Error);  // even
  ChainOptions o2;
  o2.dim = 2;
  EXPECT_THROW(ChainPolicyEvaluator(ChainProblem(o2), 101), Error);
}

// ---- the kinked chain (kinked_chain.hpp) ---------------------------------------------------

// max over x in {0, 0.01, ..., 1} and a of |Q(x, a) - rho(x, a) - gamma E[V(s') | x, a]|, with
// Q, pi and V(y) = sum_b pi(b | y) Q(y, b) taken from the problem's public Q() and Policy() only
// and the expectation by composite Simpson on 20001 points (the clipped atoms exactly):
// independent of the solver's trapezoid nodes, weights, LU and interpolation.
double MaxKinkedBellmanResidual(const ReferenceProblem& p, const ChainProblem& chain) {
  const auto& o = chain.options();
  const Eigen::MatrixXd y = Eigen::VectorXd::LinSpaced(20001, 0.0, 1.0);
  const Eigen::VectorXd v = (p.Q(y).array() * p.Policy(y).array()).rowwise().sum();
  const Eigen::MatrixXd x = Eigen::VectorXd::LinSpaced(101, 0.0, 1.0);
  const Eigen::MatrixXd q = p.Q(x);
  double worst = 0.0;
  for (Eigen::Index i = 0; i < x.rows(); ++i)
    for (int a = 0; a < o.num_actions; ++a)
      worst = std::max(worst, std::abs(q(i, a) - chain.Rho(x(i, 0), a) -
                                       o.gamma * SimpsonNextValue(o, x(i, 0), a, v)));
  return worst;
}

TEST(KinkedChainProblem, SatisfiesItsBellmanEquationToDiscretizationAccuracy) {
  const KinkedChainProblem p{KinkedChainOptions{}};
  const double residual = MaxKinkedBellmanResidual(p, p.chain());
  std::printf("kinked chain: max Bellman residual %.2e, halved-grid estimate %.2e\n", residual,
              p.DiscretizationError());
  // The trapezoid rule on 1001 nodes is O(h^2) = O(1e-6) relative to the O(1) values (the
  // kinks of V at c_a = 1/3, 2/3 fall between nodes and keep it O(h^2)); Simpson on 20001
  // points is far finer (its own O(h^2) at the kinks is ~1e-8). The residual is the solver's
  // discretization error: below its halved-grid estimate and below 1e-5, two orders under the
  // smallest errors the sample-complexity sweeps measure (~1e-3).
  EXPECT_LT(residual, 1e-5);
  EXPECT_LT(residual, p.DiscretizationError());
  EXPECT_GT(p.DiscretizationError(), 0.0);
  // The check can fail: a 33-node solve (h = 1/32) violates the equation by far more.
  KinkedChainOptions coarse;
  coarse.nodes = 33;
  const KinkedChainProblem c(coarse);
  EXPECT_GT(MaxKinkedBellmanResidual(c, c.chain()), 1e-4);
}

TEST(KinkedChainProblem, AgreesWithMonteCarloRolloutsOfItsStateDependentPolicy) {
  const KinkedChainOptions o;
  const KinkedChainProblem p(o);
  std::mt19937_64 rng = base::MakeGenerator(13);
  const int rollouts = 20000, horizon = 300;  // 0.9^300 / (1 - 0.9) = 2e-13: negligible
  for (const double x0 : {0.05, 1.0 / 3.0, 0.6, 0.97}) {  // 1/3: at action 0's kink
    for (int a0 = 0; a0 < 2; ++a0) {
      const double q = p.Q(Eigen::MatrixXd::Constant(1, 1, x0))(0, a0);
      const auto [mean, se] = MonteCarloReturn(
          p.chain(), Eigen::VectorXd::Constant(1, x0), a0, rollouts, horizon, rng,
          [&](const Eigen::VectorXd& s) -> Eigen::VectorXd {
            return KinkedChainPolicy(o, s.transpose()).row(0).transpose();
          });
      std::printf("kinked chain: x0 %.3f a0 %d: Q %.5f, Monte Carlo %.5f (se %.1e)\n", x0, a0, q,
                  mean, se);
      // 4 standard errors (fixed seed; a false failure has probability ~6e-5 per point).
      EXPECT_NEAR(mean, q, 4.0 * se) << "x0 " << x0 << " a0 " << a0 << " se " << se;
    }
  }
}

TEST(KinkedChainProblem, HasTwoActionsAStateDependentPolicyAndQSmoothnessThreeHalves) {
  const KinkedChainOptions o;
  const KinkedChainProblem p(o);
  EXPECT_EQ(p.num_actions(), 2);
  EXPECT_DOUBLE_EQ(p.gamma(), 0.9);
  // Q^pi(., a) = |x - c_a| + gamma (C^infinity): in H^s iff s < 3/2 (kinked_chain.hpp).
  EXPECT_DOUBLE_EQ(p.QSmoothness(), 1.5);
  const Eigen::MatrixXd pi = p.Policy(Eigen::Vector3d(0.0, 0.5, 1.0));
  EXPECT_NEAR(pi(0, 1), 0.1 + 0.8 / (1.0 + std::exp(-5.0)), 1e-15);  // mostly right on the left
  EXPECT_NEAR(pi(1, 1), 0.5, 1e-15);
  EXPECT_NEAR(pi(2, 1), 0.1 + 0.8 / (1.0 + std::exp(5.0)), 1e-15);
  EXPECT_LT((pi.rowwise().sum().array() - 1.0).abs().maxCoeff(), 1e-15);
  // Samples: a ~ pi(. | s), within 5 standard errors; next-action probabilities are pi(. | s').
  std::mt19937_64 rng = base::MakeGenerator(2);
  const base::Transitions t = p.Sample(20000, rng);
  t.Validate();
  EXPECT_NEAR((t.actions.array() == 1).cast<double>().mean(), p.Policy(t.states).col(1).mean(),
              5 * std::sqrt(0.25 / 20000));
  EXPECT_LT((t.next_action_probs - p.Policy(t.next_states)).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(p.LinfGrid().rows(), 20000);
}

TEST(KinkedChainProblem, FiniteVersionIsTheNystromSolveOnItsNodes) {
  KinkedChainOptions o;
  o.states = 21;
  const TabularReference finite = KinkedChainTabular(o);
  // ChainPolicyEvaluator on the same 21 nodes solves the same linear system by a dense LU of
  // its own assembly; tabular::EvaluatePolicy uses a sparse LU: round-off apart (Q ~ 3).
  o.states = 0;
  const ChainProblem chain(o.Chain());
  const ChainPolicyEvaluator ev(chain, 21);
  const ChainPolicySolution sol = ev.Evaluate(
      [&](const Eigen::Ref<const Eigen::MatrixXd>& s) { return KinkedChainPolicy(o, s); });
  EXPECT_LT((finite.q() - ev.Q(sol, ev.nodes())).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_EQ(finite.LinfGrid().rows(), 21);
  std::mt19937_64 rng = base::MakeGenerator(4);
  const base::Transitions t = finite.Sample(1000, rng);
  t.Validate();
  EXPECT_TRUE((t.states.array() == t.states.array().round()).all());  // state indices
  EXPECT_THROW(finite.Q(Eigen::MatrixXd::Constant(1, 1, 0.5)), Error);
  EXPECT_EQ(MakeKinkedChain(o)->Describe().rfind("kinked chain gamma", 0), 0u);
}

TEST(KinkedChainProblem, RefusesBadOptionsNamingTheKey) {
  const auto error_of = [](const KinkedChainOptions& o) {
    return testing::ErrorOf([&] { MakeKinkedChain(o); });
  };
  KinkedChainOptions o;
  o.policy_floor = 0.5;
  EXPECT_NE(error_of(o).find("policy_floor"), std::string::npos) << error_of(o);
  o = {};
  o.states = 1;
  EXPECT_NE(error_of(o).find("states"), std::string::npos) << error_of(o);
  o = {};
  o.nodes = 100;
  EXPECT_NE(error_of(o).find("nodes"), std::string::npos) << error_of(o);
  o = {};
  o.states = 5;
  EXPECT_THROW(KinkedChainProblem{o}, Error);  // the continuous class needs states = 0
}

}  // namespace chain_test
}  // namespace rkhs::reference
