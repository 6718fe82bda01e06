// Tests of RKHS-PPO's state-value baseline (training.q_baseline = state-value): the V_hat fit
// and the reward transform whose fixed point is Q - V_hat, against closed forms and the exact
// solution of the empirical tabular MDP.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "testing/transitions.hpp"

namespace rkhs::policy {
namespace q_baseline_test {

eval::FixedPointKrr::Options Krr(double lambda, double gamma) {
  eval::FixedPointKrr::Options o;
  o.lambda = lambda;
  o.gamma = gamma;
  o.next_action = eval::NextActionForm::kExpected;
  o.solver = eval::SolverType::kDenseLu;
  o.standardize = false;
  return o;
}

kernels::Kernel Delta() {
  kernels::KernelParams p;
  p.type = kernels::KernelType::kDelta;
  return kernels::Kernel(p);
}

// Q_hat(s, a) = V_hat(s) + Q_tilde(s, a) (baseline) or the direct fit, at the given states.
Eigen::MatrixXd FitQ(const base::Transitions& data, double lambda, double gamma, bool baseline) {
  const kernels::StateActionKernel kernel(Delta(), data.num_actions);
  base::Transitions d = data;
  Eigen::MatrixXd v = Eigen::MatrixXd::Zero(data.size(), 1);
  eval::FixedPointKrr vfit(Krr(lambda, gamma));
  if (baseline) {
    const eval::SolveReport vr = FitStateValueBaseline(vfit, Delta(), gamma, d);
    EXPECT_TRUE(vr.converged) << vr.message;
    v = EvaluateExpansion(vfit.expansion(), data.states);
  }
  eval::FixedPointKrr qfit(Krr(lambda, gamma));
  const eval::SolveReport qr = qfit.Fit(d, kernel);
  EXPECT_TRUE(qr.converged) << qr.message;
  Eigen::MatrixXd q = EvaluateExpansion(qfit.expansion(), data.states);
  return q.colwise() + v.col(0);
}

// One continuing state, reward -1, gamma = 0.9: Q^pi = -10 for both actions whatever pi. Action
// 1 is taken once in 100 transitions. The ridge (lambda n = 0.1) shrinks the direct fit of the
// rare action towards 0; around V_hat it is shrunk towards V_hat instead.
TEST(QBaseline, RemovesTheRidgeShrinkOfARarelyTakenAction) {
  const int n = 100;
  base::Transitions t;
  t.num_actions = 2;
  t.states = Eigen::MatrixXd::Zero(n, 1);
  t.next_states = t.states;
  t.actions = Eigen::VectorXi::Zero(n);
  t.actions(n - 1) = 1;
  t.rewards = Eigen::VectorXd::Constant(n, -1.0);
  t.done = Eigen::VectorXd::Zero(n);
  t.next_action_probs.resize(n, 2);
  t.next_action_probs.col(0).setConstant(0.99);
  t.next_action_probs.col(1).setConstant(0.01);
  const double lambda = 1e-3, gamma = 0.9;

  // V_hat by hand: K = C = 1 1^T (one state, one action), so (1 - gamma) 1 1^T b + lambda n b = r
  // gives b = c 1 with c = -1 / (n (1 - gamma + lambda)), and V_hat = n c = -1 / (1 - gamma + lambda).
  {
    base::Transitions d = t;
    eval::FixedPointKrr vfit(Krr(lambda, gamma));
    ASSERT_TRUE(FitStateValueBaseline(vfit, Delta(), gamma, d).converged);
    const double v_hat = -1.0 / (1.0 - gamma + lambda);
    EXPECT_NEAR(EvaluateExpansion(vfit.expansion(), t.states.topRows(1))(0, 0), v_hat, 1e-12);
    // The transformed reward r - V_hat + gamma V_hat (no terminal rows), exactly.
    for (int i = 0; i < n; ++i)
      EXPECT_NEAR(d.rewards(i), -1.0 - (1.0 - gamma) * v_hat, 1e-12) << i;
  }

  const Eigen::MatrixXd direct = FitQ(t, lambda, gamma, false);
  const Eigen::MatrixXd around_v = FitQ(t, lambda, gamma, true);
  // The direct fit by hand: by symmetry beta = u on the 99 action-0 rows and w on the last, and
  // Q0 = 99 u, Q1 = w solve (lambda n = 0.1, C's row = 0.99 Q0 + 0.01 Q1 for every row)
  //   Q0 (1 + lambda n / 99) - gamma (0.99 Q0 + 0.01 Q1) = -1,
  //   Q1 (1 + lambda n)      - gamma (0.99 Q0 + 0.01 Q1) = -1.
  const double ln = lambda * n;
  Eigen::Matrix2d m;
  m << 1.0 + ln / 99.0 - gamma * 0.99, -gamma * 0.01, -gamma * 0.99, 1.0 + ln - gamma * 0.01;
  const Eigen::Vector2d q_direct = m.lu().solve(Eigen::Vector2d(-1.0, -1.0));
  EXPECT_NEAR(direct(0, 0), q_direct(0), 1e-9);
  EXPECT_NEAR(direct(0, 1), q_direct(1), 1e-9);
  // So the rare action looks better by q_direct(1) - q_direct(0) = 0.88 (Q^pi: 0 difference).
  ASSERT_GT(q_direct(1) - q_direct(0), 0.8);
  // Around V_hat the error is V_hat's, |-1/(0.1 + 1e-3) + 10| = 0.099 (O(lambda / (1 - gamma)^2)),
  // plus the Q_tilde fit's shrink of a residual reward of 0.0099: below 0.2 on both actions,
  // and the spurious advantage of the rare action is below 0.01 (the shrink of the residual).
  EXPECT_NEAR(around_v(0, 0), -10.0, 0.2);
  EXPECT_NEAR(around_v(0, 1), -10.0, 0.2);
  EXPECT_LT(std::abs(around_v(0, 1) - around_v(0, 0)), 0.01);
}

// A random tabular data set (5 states, 3 actions, terminal rows, every pair visited) with the
// delta kernel and lambda -> 0: both fits reach the empirical MDP's Q^pi (certainty
// equivalence), computed here by a dense solve of Q = r_hat + gamma P_hat Pi Q.
TEST(QBaseline, TabularLimitEqualsTheEmpiricalMdpWithAndWithoutIt) {
  const int S = 5, A = 3, per_pair = 20, n = S * A * per_pair;
  const double gamma = 0.95;
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> next(0, S - 1);
  std::uniform_real_distribution<double> unif(0.0, 1.0);
  Eigen::MatrixXd pi(S, A);  // pi(a | s) at the next state
  for (int s = 0; s < S; ++s) {
    for (int a = 0; a < A; ++a) pi(s, a) = 0.2 + unif(rng);
    pi.row(s) /= pi.row(s).sum();
  }
  base::Transitions t;
  rkhs::testing::ResizeScalarTransitions(t, n, A);
  Eigen::MatrixXd r_hat = Eigen::MatrixXd::Zero(S, A);
  Eigen::MatrixXd p_cont = Eigen::MatrixXd::Zero(S * A, S);  // empirical P(s' | s, a), not done
  int i = 0;
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a)
      for (int j = 0; j < per_pair; ++j, ++i) {
        const int s2 = next(rng);
        t.states(i, 0) = s;
        t.actions(i) = a;
        t.rewards(i) = -1.0 + 0.5 * a + unif(rng);
        t.next_states(i, 0) = s2;
        t.done(i) = unif(rng) < 0.1 ? 1.0 : 0.0;
        t.next_action_probs.row(i) = pi.row(s2);
        r_hat(s, a) += t.rewards(i) / per_pair;
        if (t.done(i) == 0.0) p_cont(s * A + a, s2) += 1.0 / per_pair;
      }
  // Q = r_hat + gamma P_cont Pi Q, with (Pi Q)(s') = sum_a' pi(a'|s') Q(s', a').
  Eigen::MatrixXd m = Eigen::MatrixXd::Identity(S * A, S * A);
  for (int row = 0; row < S * A; ++row)
    for (int s2 = 0; s2 < S; ++s2)
      for (int a2 = 0; a2 < A; ++a2) m(row, s2 * A + a2) -= gamma * p_cont(row, s2) * pi(s2, a2);
  Eigen::VectorXd r_vec(S * A);
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a) r_vec(s * A + a) = r_hat(s, a);
  const Eigen::VectorXd q_exact = m.lu().solve(r_vec);

  // lambda = 1e-9: the ridge bias is O(lambda n / count) times |Q| ~ 1e-9 * 300 / 20 * 20 = 3e-7.
  const double lambda = 1e-9;
  Eigen::MatrixXd states(S, 1);
  for (int s = 0; s < S; ++s) states(s, 0) = s;
  for (const bool baseline : {false, true}) {
    const kernels::StateActionKernel kernel(Delta(), A);
    base::Transitions d = t;
    Eigen::VectorXd v = Eigen::VectorXd::Zero(S);
    eval::FixedPointKrr vfit(Krr(lambda, gamma));
    if (baseline) {
      ASSERT_TRUE(FitStateValueBaseline(vfit, Delta(), gamma, d).converged);
      v = EvaluateExpansion(vfit.expansion(), states).col(0);
    }
    eval::FixedPointKrr qfit(Krr(lambda, gamma));
    ASSERT_TRUE(qfit.Fit(d, kernel).converged);
    const Eigen::MatrixXd q = EvaluateExpansion(qfit.expansion(), states);
    for (int s = 0; s < S; ++s)
      for (int a = 0; a < A; ++a)
        EXPECT_NEAR(q(s, a) + v(s), q_exact(s * A + a), 1e-5)
            << "baseline " << baseline << " s " << s << " a " << a;
  }
}

TEST(QBaseline, OptionIsPublishedAndIncompatibleEstimatorIsRefused) {
  RkhsPpo::Options o;
  RkhsPpo::Options::Schema().Set(o, "training.q_baseline", "state-value");
  EXPECT_EQ(o.q_baseline, QBaseline::kStateValue);
  std::string why;
  try {
    RkhsPpo::Options::Schema().Set(o, "training.q_baseline", "mean");
    ADD_FAILURE() << "an unknown baseline was accepted";
  } catch (const Error& e) {
    why = e.what();
  }
  EXPECT_NE(why.find("q_baseline"), std::string::npos) << why;
  o.q_estimator = QEstimator::kImportanceWeighted;
  o.kernel.type = kernels::KernelType::kDelta;
  o.standardize = Standardization::kNone;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("training.q_baseline"), std::string::npos) << why;
}

// Training with the baseline is deterministic and differs from training without it (the option
// reaches the fit), on analytic Acrobot for 3 iterations.
TEST(QBaseline, ReachesTheTrainerDeterministically) {
  RkhsPpo::Options o;
  o.max_iterations = 3;
  o.samples.initial = 300;
  o.eval_every = 0;
  o.q_baseline = QBaseline::kStateValue;
  auto run = [&](const RkhsPpo::Options& opt) {
    const auto env = envs::MakeEnvironment("acrobot");
    return RkhsPpo(opt).Train(*env);
  };
  const Summary a = run(o), b = run(o);
  RkhsPpo::Options none = o;
  none.q_baseline = QBaseline::kNone;
  const Summary c = run(none);
  ASSERT_EQ(a.iterations.size(), 3u);
  ASSERT_EQ(c.iterations.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(a.iterations[k].step_size, b.iterations[k].step_size);
    EXPECT_EQ(a.iterations[k].q_rkhs_norm, b.iterations[k].q_rkhs_norm);
    EXPECT_EQ(a.iterations[k].mean_reward, b.iterations[k].mean_reward);
    EXPECT_EQ(a.iterations[k].kl, b.iterations[k].kl);
  }
  // Iteration 1's rollout is the same uniform policy's; its Q_tilde differs from Q_hat.
  EXPECT_EQ(a.iterations[0].mean_reward, c.iterations[0].mean_reward);
  EXPECT_NE(a.iterations[0].q_rkhs_norm, c.iterations[0].q_rkhs_norm);
}

}  // namespace q_baseline_test
}  // namespace rkhs::policy
