// Continuous IRL reward updates: with the expert's samples as the agent's the discriminator is
// h ≈ 0 and no update adds anything to the reward; AIRL's shaping leaves the soft-optimal
// policy of a tabular MDP unchanged (against the tabular module's exact soft values); the
// absorbing-state value of terminal transitions.
#include "rkhs/irl/continuous_irl.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/tabular/mdp.hpp"
#include "rkhs/tabular/soft_values.hpp"
#include "testing/box2d_cartpole.hpp"
#include "testing/transitions.hpp"

namespace rkhs::irl {
namespace continuous_irl_test {

base::Transitions Synthetic(Eigen::Index n, std::uint64_t seed) {
  return testing::SyntheticIrlTransitions(n, seed);
}

ContinuousIrlOptions Options(ContinuousUpdate update) {
  ContinuousIrlOptions o;
  o.update = update;
  o.step = 0.5;
  o.beta = 2.0;
  o.discriminator.landmarks = 100;
  o.discriminator.l2_points = 4;
  return o;
}

kernels::KernelParams Bandwidth(double h) {
  kernels::KernelParams p;
  p.bandwidth = h;
  return p;
}

constexpr ContinuousUpdate kAll[] = {ContinuousUpdate::kFunctional, ContinuousUpdate::kGail,
                                     ContinuousUpdate::kAirl, ContinuousUpdate::kFairl};

// The value every rule gives at h = 0 (D = 1/2): functional adds eps beta 0 to (1 - eps) r;
// gail log(1/2); fairl exp(0)(-0) = 0; airl's reward log D - log(1 - D) = 0 (its f = g + gamma
// phi' - phi at the optimum equals log pi(a|s), the offset, here a constant: pi is uniform; the
// "shaping" form returns that f = log(1/2)).
double ValueAtZero(ContinuousUpdate u) {
  switch (u) {
    case ContinuousUpdate::kGail:
      return -std::log(2.0);
    default:
      return 0.0;
  }
}

TEST(ContinuousIrl, IdenticalSamplesGiveZeroLogitAndAddNothing) {
  // The same samples in both classes: the class-weighted gradient at theta = 0 cancels exactly,
  // so Newton stops there and h = 0 to round-off; every update then yields its h = 0 value.
  const base::Transitions demos = Synthetic(400, 1);
  const Eigen::VectorXd log_pi = Eigen::VectorXd::Constant(demos.size(), std::log(0.5));
  for (ContinuousUpdate u : kAll) {
    ContinuousIrl irl(Options(u), demos, Bandwidth(1.0), 0.99, 3);
    double h_abs = 1.0;
    const DiscriminatorReport rep = irl.Update(demos, log_pi, demos, log_pi, 5, &h_abs);
    EXPECT_EQ(h_abs, 0.0);
    EXPECT_NEAR(rep.log_loss, std::log(2.0), 1e-12);
    const Eigen::VectorXd r = irl.reward().Evaluate(demos, false, &log_pi);
    for (Eigen::Index i = 0; i < r.size(); ++i) {
      // Terminal rows carry the absorbing value gamma r_abs / (1 - gamma) = 99 r_abs.
      const double expect =
          ValueAtZero(u) * (demos.done(i) > 0.5 && u != ContinuousUpdate::kAirl ? 1.0 + 99.0 : 1.0);
      ASSERT_NEAR(
          r(i), u == ContinuousUpdate::kAirl && demos.done(i) > 0.5 ? ValueAtZero(u) : expect, 1e-9)
          << base::EnumName(u) << " row " << i;
    }
  }
}

// A random function of the state index s in {0, ..., S-1} as a delta-kernel expansion (the
// tabular regime of the continuous reward): centre s carries the coefficient 2 z_s, z ~ N(0, 1).
kernels::KernelExpansion RandomStateFunction(int S, std::normal_distribution<double>& z,
                                             std::mt19937_64& rng) {
  kernels::KernelParams delta;
  delta.type = kernels::KernelType::kDelta;
  kernels::KernelExpansion e;
  e.kernel = kernels::StateActionKernel(kernels::Kernel(delta), 1);
  e.standardizer = kernels::Standardizer::Identity(1);
  e.centers = Eigen::VectorXd::LinSpaced(S, 0, S - 1);
  e.center_actions = Eigen::VectorXi::Zero(S);
  e.coefficients.resize(S);
  for (int s = 0; s < S; ++s) e.coefficients(s) = 2.0 * z(rng);
  return e;
}

// Seed 001's AIRL reward is the discriminator's log-odds, r = log D - log(1 - D) with D =
// exp(f) / (exp(f) + pi(a|s)), i.e. f - log pi(a|s); the "shaping" form keeps f alone. Checked
// against D written out on random g, phi (delta-kernel expansions on 5 states) and random
// policies: f itself to 1e-12, the log-odds to 1e-10 (1 - D computed in double precision loses
// digits: relative error ~1e-16 / (1 - D), and |f| <= ~10 here puts 1 - D above ~2e-5, so
// ~5e-12); the identical-samples fit gives 0 with log-ratio and f = log(1/2) with shaping.
TEST(ContinuousIrl, AirlLogRatioRewardIsTheDiscriminatorsLogOdds) {
  const int S = 5;
  std::mt19937_64 rng(9);
  std::normal_distribution<double> z(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.05, 0.95);
  kernels::KernelExpansion g = RandomStateFunction(S, z, rng);
  kernels::KernelExpansion phi = RandomStateFunction(S, z, rng);
  const double gamma = 0.9, bias = 0.3;
  const int n = 40;
  base::Transitions t;
  t.Resize(n, 1, 2);
  t.rewards.setZero();
  Eigen::VectorXd pi(n);
  std::uniform_int_distribution<int> state(0, S - 1);
  for (int i = 0; i < n; ++i) {
    t.states(i, 0) = state(rng);
    t.next_states(i, 0) = state(rng);
    t.actions(i) = i % 2;
    t.done(i) = i % 7 == 0 ? 1.0 : 0.0;
    pi(i) = u01(rng);
  }
  const Eigen::VectorXd log_pi = pi.array().log().matrix();
  LearnedReward ratio(ContinuousUpdate::kAirl, GailForm::kLogD, gamma, false,
                      AirlRewardForm::kLogRatio);
  LearnedReward shaping(ContinuousUpdate::kAirl, GailForm::kLogD, gamma, false,
                        AirlRewardForm::kShaping);
  ratio.SetAirl(g, bias, phi, 0.0);
  shaping.SetAirl(g, bias, phi, 0.0);
  EXPECT_TRUE(ratio.needs_log_pi());
  EXPECT_FALSE(shaping.needs_log_pi());
  const Eigen::VectorXd r = ratio.Evaluate(t, false, &log_pi);
  const Eigen::VectorXd f = shaping.Evaluate(t);
  for (int i = 0; i < n; ++i) {
    const int s = static_cast<int>(t.states(i, 0)), sn = static_cast<int>(t.next_states(i, 0));
    const double fi = g.coefficients(s) + bias + gamma * (1.0 - t.done(i)) * phi.coefficients(sn) -
                      phi.coefficients(s);
    const double d = std::exp(fi) / (std::exp(fi) + pi(i));
    EXPECT_NEAR(f(i), fi, 1e-12) << i;
    EXPECT_NEAR(r(i), std::log(d) - std::log(1.0 - d), 1e-10) << i;
  }
  // The log-ratio form cannot be evaluated without log pi of the batch.
  EXPECT_THROW(ratio.Evaluate(t), Error);
  const Eigen::VectorXd short_log_pi = log_pi.head(3);
  EXPECT_THROW(ratio.Evaluate(t, false, &short_log_pi), Error);

  // Through the loop's update: identical samples (D = 1/2) give the log-odds 0 with log-ratio
  // and f = log pi = log(1/2) with shaping (the pre-seed form, kept by name).
  const base::Transitions demos = Synthetic(400, 1);
  const Eigen::VectorXd half = Eigen::VectorXd::Constant(demos.size(), std::log(0.5));
  for (AirlRewardForm form : {AirlRewardForm::kLogRatio, AirlRewardForm::kShaping}) {
    ContinuousIrlOptions o = Options(ContinuousUpdate::kAirl);
    o.airl_reward = form;
    o.absorbing = false;
    ContinuousIrl irl(o, demos, Bandwidth(1.0), 0.99, 3);
    irl.Update(demos, half, demos, half, 5, nullptr);
    const Eigen::VectorXd rr = irl.reward().Evaluate(demos, false, &half);
    const double expect = form == AirlRewardForm::kLogRatio ? 0.0 : std::log(0.5);
    for (Eigen::Index i = 0; i < rr.size(); ++i)
      ASSERT_NEAR(rr(i), expect, 1e-9) << base::EnumName(form) << " row " << i;
  }
  EXPECT_EQ(ContinuousIrlOptions{}.airl_reward, AirlRewardForm::kLogRatio);
  EXPECT_TRUE(ContinuousIrlOptions::Schema().Has("irl.airl_reward"));
}

TEST(ContinuousIrl, FreshExpertSamplesGiveSmallLogitAndLeaveTheRewardUnchanged) {
  // Agent samples drawn afresh from the expert's distribution: h ≈ 0 statistically. The held-out
  // L2 chooses strong shrinkage, and |h| stays below 0.1 on every sample (at n = 1500 per class
  // the measured max is 0.017 with these seeds; a discriminator between the synthetic data and
  // a shifted copy, below, reaches |h| > 1).
  const base::Transitions demos = Synthetic(1500, 11);
  const base::Transitions agent = Synthetic(1500, 12);
  ContinuousIrl irl(Options(ContinuousUpdate::kFunctional), demos, Bandwidth(1.0), 0.99, 3);
  irl.Update(agent, {}, demos, {}, 5, nullptr);
  const LearnedReward r1 = irl.reward();
  const Eigen::VectorXd h1 = r1.Evaluate(demos) / (0.5 * 2.0);  // r = eps beta h from r0 = 0
  // Non-terminal rows: r = eps beta h.
  double worst = 0.0;
  for (Eigen::Index i = 0; i < demos.size(); ++i)
    if (demos.done(i) < 0.5) worst = std::max(worst, std::abs(h1(i)));
  EXPECT_LT(worst, 0.1);
  std::printf("fresh expert samples: max |h| = %.4f\n", worst);

  // A second functional update with h ≈ 0 contracts r by (1 - eps) and adds eps beta h ≈ 0:
  // r2 - (1 - eps) r1 stays within eps beta 0.1 = 0.1 on non-terminal rows.
  const Eigen::VectorXd before = irl.reward().Evaluate(demos);
  irl.Update(Synthetic(1500, 13), {}, demos, {}, 6, nullptr);
  const Eigen::VectorXd after = irl.reward().Evaluate(demos);
  for (Eigen::Index i = 0; i < demos.size(); ++i)
    if (demos.done(i) < 0.5) {
      ASSERT_NEAR(after(i), 0.5 * before(i), 0.1) << i;
    }

  // GAIL and FAIRL: rewards within their Lipschitz bound of the h = 0 values (|d log D / dh|
  // <= 1; |d exp(h)(-h)/dh| = |exp(h)(1 + h)| <= 1.22 on |h| <= 0.1).
  for (ContinuousUpdate u : {ContinuousUpdate::kGail, ContinuousUpdate::kFairl}) {
    ContinuousIrl other(Options(u), demos, Bandwidth(1.0), 0.99, 3);
    other.Update(agent, {}, demos, {}, 5, nullptr);
    const Eigen::VectorXd r = other.reward().Evaluate(demos);
    for (Eigen::Index i = 0; i < demos.size(); ++i)
      if (demos.done(i) < 0.5) {
        ASSERT_NEAR(r(i), ValueAtZero(u), 1.22 * 0.1) << i;
      }
  }

  // Control: a shifted agent is told apart (the test can fail).
  base::Transitions shifted = agent;
  shifted.states.col(0).array() += 1.5;
  ContinuousIrl control(Options(ContinuousUpdate::kFunctional), demos, Bandwidth(1.0), 0.99, 3);
  control.Update(shifted, {}, demos, {}, 5, nullptr);
  EXPECT_GT(control.reward().Evaluate(demos).cwiseAbs().maxCoeff() / (0.5 * 2.0), 1.0);
}

// A 5-state, 2-action Garnet MDP; g(s) and phi(s) random. The AIRL reward r(s, a, s') = g(s) +
// gamma phi(s') - phi(s), averaged over s' ~ P(.|s, a), has exactly the soft-optimal policy of
// g (soft Q and V both shift by -phi(s)).
TEST(ContinuousIrl, AirlShapingLeavesTheSoftOptimalPolicyUnchanged) {
  const tabular::TabularMdp mdp = tabular::Garnet(5, 2, 3, 17, 0.9);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> z(0.0, 1.0);
  const int S = mdp.num_states, A = mdp.num_actions;
  kernels::KernelExpansion g = RandomStateFunction(S, z, rng);
  kernels::KernelExpansion phi = RandomStateFunction(S, z, rng);
  auto expected_reward = [&](double sign) {
    LearnedReward r(ContinuousUpdate::kAirl, GailForm::kLogD, mdp.gamma, false,
                    AirlRewardForm::kShaping);
    kernels::KernelExpansion p = phi;
    p.coefficients *= sign;
    r.SetAirl(g, 0.0, p, 0.0);
    // Every (s, a, s') as a transition.
    base::Transitions t;
    const int n = S * A * S;
    t.Resize(n, 1, A);
    t.rewards.setZero();
    t.done.setZero();
    for (int s = 0, i = 0; s < S; ++s)
      for (int a = 0; a < A; ++a)
        for (int sn = 0; sn < S; ++sn, ++i) {
          t.states(i, 0) = s;
          t.actions(i) = a;
          t.next_states(i, 0) = sn;
        }
    const Eigen::VectorXd rsas = r.Evaluate(t);
    Eigen::MatrixXd R = Eigen::MatrixXd::Zero(S, A);
    const Eigen::MatrixXd P(mdp.transitions);
    for (int s = 0, i = 0; s < S; ++s)
      for (int a = 0; a < A; ++a)
        for (int sn = 0; sn < S; ++sn, ++i) R(s, a) += P(mdp.Row(s, a), sn) * rsas(i);
    return R;
  };
  Eigen::MatrixXd G(S, A);
  for (int s = 0; s < S; ++s) G.row(s).setConstant(g.coefficients(s));
  tabular::SoftValueOptions so;
  so.tolerance = 1e-13;
  const tabular::SoftValues base_values = tabular::SolveSoftValues(mdp, G, so);
  const tabular::SoftValues shaped = tabular::SolveSoftValues(mdp, expected_reward(1.0), so);
  // Soft VI to 1e-13 in V: the policies agree to ~1e-12; 1e-9 leaves room for the solver.
  EXPECT_LT((shaped.policy - base_values.policy).cwiseAbs().maxCoeff(), 1e-9);
  // Q shifts by exactly -phi(s): the shaping is the potential-based one.
  for (int s = 0; s < S; ++s)
    EXPECT_NEAR(shaped.v(s), base_values.v(s) - phi.coefficients(s), 1e-9);
  // Control (the test can fail): adding phi(s') without the matching -phi(s) / gamma is not
  // potential-based and changes the policy.
  Eigen::MatrixXd R_bad = G;
  const Eigen::MatrixXd P(mdp.transitions);
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a)
      for (int sn = 0; sn < S; ++sn) R_bad(s, a) += P(mdp.Row(s, a), sn) * phi.coefficients(sn);
  const tabular::SoftValues bad = tabular::SolveSoftValues(mdp, R_bad, so);
  EXPECT_GT((bad.policy - base_values.policy).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(ContinuousIrl, AbsorbingValueOnTerminalTransitions) {
  EXPECT_EQ(AbsorbingLogRatio(3, 100, 3, 100), 0.0);
  // The expert never terminates, the agent often: the absorbing state is penalized.
  EXPECT_NEAR(AbsorbingLogRatio(0, 999, 99, 999), std::log(0.5 / 1000) - std::log(99.5 / 1000),
              1e-15);
  EXPECT_NEAR(GailReward(0.0, GailForm::kLogD), -std::log(2.0), 1e-15);
  EXPECT_NEAR(GailReward(0.0, GailForm::kNegLogOneMinusD), std::log(2.0), 1e-15);
  EXPECT_NEAR(GailReward(-800.0, GailForm::kLogD), -800.0, 1e-9);  // no overflow
  EXPECT_NEAR(FairlReward(1.0), -std::exp(1.0), 1e-15);
}

// The IRL loop on a short CartPole run (4 IRL iterations of one RKHS-PPO iteration of 300
// transitions; the uniform policy's episodes as demonstrations): irl.step_power makes the
// functional step eps_j = step j^-p, and irl.freeze_accuracy keeps the reward whenever the
// discriminator's balanced accuracy is at or below it. With the threshold just below 1 every
// fit here is at or below it: the reward never leaves zero (no centres, norm 0); with 0 (the
// default) every fit updates.
std::vector<IrlIteration> ShortLoop(const ContinuousIrlOptions& ci) {
  const auto env = rkhs::testing::MakeBox2dCartPole();
  policy::RkhsPpo::Options po;
  po.max_iterations = 4;
  po.eval_every = 0;
  po.samples.initial = 300;
  const policy::SoftmaxPolicy uniform(env->spec().num_actions, env->spec().obs_dim);
  const Demonstrations demos = RecordEpisodes(uniform, *env, 8, 3);
  policy::RkhsPpo learner(po);
  ContinuousIrl irl(ci, demos.data, kernels::KernelParams{}, po.krr.gamma, 7);
  irl.Attach(learner);
  const policy::Summary s = learner.Train(*env);
  EXPECT_TRUE(s.usable()) << s.message;
  return irl.iterations();
}

TEST(ContinuousIrl, DecayingStepAndFreezingAtChanceAccuracy) {
  ContinuousIrlOptions ci;
  ci.ppo_iterations = 1;
  ci.discriminator.landmarks = 40;
  ci.discriminator.l2_points = 3;
  ci.step = 0.5;
  ci.step_power = 1.0;
  const std::vector<IrlIteration> decaying = ShortLoop(ci);
  ASSERT_EQ(decaying.size(), 4u);
  for (const IrlIteration& r : decaying) {
    EXPECT_DOUBLE_EQ(r.step, 0.5 / r.irl_iteration);
    EXPECT_EQ(r.reward_updated, 1);
  }
  EXPECT_GT(decaying.back().reward_centers, 0);

  ci.step_power = 0.0;
  ci.freeze_accuracy = 0.999999;  // at or above every balanced accuracy these fits reach
  const std::vector<IrlIteration> frozen = ShortLoop(ci);
  ASSERT_EQ(frozen.size(), 4u);
  for (const IrlIteration& r : frozen) {
    EXPECT_DOUBLE_EQ(r.step, 0.5);
    ASSERT_LT(r.discriminator.accuracy, ci.freeze_accuracy);
    EXPECT_EQ(r.reward_updated, 0);
    EXPECT_EQ(r.reward_centers, 0);
    EXPECT_EQ(r.reward_rkhs_norm, 0.0);
  }
}

TEST(ContinuousIrl, RejectsBadOptions) {
  const base::Transitions demos = Synthetic(50, 1);
  ContinuousIrlOptions o;
  o.step = 1.5;
  EXPECT_THROW(ContinuousIrl(o, demos, Bandwidth(1.0), 0.99, 0), Error);
  o.step = 0.0;
  EXPECT_THROW(ContinuousIrl(o, demos, Bandwidth(1.0), 0.99, 0), Error);
  o.step = 0.5;
  o.step_power = -1.0;
  EXPECT_THROW(ContinuousIrl(o, demos, Bandwidth(1.0), 0.99, 0), Error);
  o.step_power = 0.0;
  o.freeze_accuracy = 1.0;
  EXPECT_THROW(ContinuousIrl(o, demos, Bandwidth(1.0), 0.99, 0), Error);
  o.freeze_accuracy = 0.0;
  o.step = 1.0;  // eps = 1: the fixed-point iteration r = beta h
  EXPECT_NO_THROW(ContinuousIrl(o, demos, Bandwidth(1.0), 0.99, 0));
  EXPECT_THROW(ContinuousIrl(ContinuousIrlOptions{}, demos, Bandwidth(1.0), 1.0, 0), Error);
  EXPECT_THROW(ContinuousIrl(ContinuousIrlOptions{}, Synthetic(1, 1), Bandwidth(1.0), 0.99, 0),
               Error);
}

}  // namespace continuous_irl_test
}  // namespace rkhs::irl
