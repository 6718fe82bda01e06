// The rollout collector and the Bernoulli bandit: transitions carry INTERFACES.md's fields with
// `done` only for termination, episodes continue across Collect calls, statistics add up.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "rkhs/envs/bandit.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/rollout.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {
namespace {

// pi(.|s) for CartPole: a weak logistic policy in theta + theta_dot (nearly random, so that
// episodes end both by termination and by a short time limit).
Eigen::VectorXd CartPoleProbs(const Eigen::VectorXd& obs) {
  const double p1 = 1.0 / (1.0 + std::exp(-(obs(2) + obs(3))));
  return Eigen::Vector2d(1.0 - p1, p1);
}

TEST(RolloutCollector, TransitionsChainAndDoneMarksOnlyTermination) {
  EnvOptions options;
  options.max_episode_steps = 30;  // short limit: both termination and truncation occur
  rkhs::rl::RolloutCollector collector(MakeEnvironment("cartpole", options), {.seed = 4});
  const rkhs::rl::Rollout r = collector.Collect(2000, rkhs::rl::SamplingPolicy(CartPoleProbs), CartPoleProbs);
  const rkhs::base::Transitions& d = r.data;
  ASSERT_EQ(d.size(), 2000);
  d.Validate();  // the colleague's validator: sizes, finite, probabilities rows sum to 1
  ASSERT_TRUE(d.has_next_actions());
  ASSERT_TRUE(d.has_next_action_probs());
  int terminal = 0, truncated = 0;
  for (Eigen::Index i = 0; i + 1 < d.size(); ++i) {
    const bool ended = d.done(i) == 1.0 || r.truncated(i) == 1;
    terminal += d.done(i) == 1.0;
    truncated += r.truncated(i);
    if (!ended) {
      // Within an episode: s'_i is s_{i+1} and the recorded next action is the one taken.
      ASSERT_EQ(d.next_states.row(i), d.states.row(i + 1)) << i;
      ASSERT_EQ(d.next_actions(i), d.actions(i + 1)) << i;
    } else {
      ASSERT_NE(d.next_states.row(i), d.states.row(i + 1)) << "a reset follows " << i;
    }
    ASSERT_EQ(d.next_action_probs.row(i),
              CartPoleProbs(d.next_states.row(i).transpose()).transpose());
    // done = 1 exactly when the next state is beyond the termination bounds.
    const Eigen::VectorXd ns = d.next_states.row(i).transpose();
    const bool outside = std::abs(ns(0)) > 2.4 || std::abs(ns(2)) > 0.20943951023931953;
    ASSERT_EQ(d.done(i) == 1.0, outside) << i;
  }
  EXPECT_GT(terminal, 10);
  EXPECT_GT(truncated, 10);
  // Finished episodes: lengths and returns (+1 per step) add up to the steps they cover.
  ASSERT_EQ(r.episode_lengths.size(), r.episode_returns.size());
  ASSERT_EQ(static_cast<int>(r.episode_lengths.size()),
            terminal + truncated + (d.done(1999) == 1.0 || r.truncated(1999)));
  const int covered = std::accumulate(r.episode_lengths.begin(), r.episode_lengths.end(), 0);
  EXPECT_EQ(covered + collector.current_episode_length(), 2000);
  for (std::size_t e = 0; e < r.episode_lengths.size(); ++e) {
    EXPECT_EQ(r.episode_returns[e], r.episode_lengths[e]);
    EXPECT_LE(r.episode_lengths[e], 30);
  }
}

TEST(RolloutCollector, EpisodesContinueAcrossCalls) {
  // Ten calls of 50 steps equal one call of 500 steps (same seeds, same policy).
  // Without next-action recording every action is drawn exactly once, where it is taken, so
  // the policy streams of the two collectors stay aligned across the call boundaries (with
  // recording, the a' drawn at the end of a call is replaced by a fresh draw from the policy
  // of the next call).
  const rkhs::rl::Policy policy = rkhs::rl::SamplingPolicy(CartPoleProbs);
  rkhs::rl::RolloutCollector many(MakeEnvironment("cartpole"), {.seed = 9, .record_next_actions = false});
  rkhs::rl::RolloutCollector one(MakeEnvironment("cartpole"), {.seed = 9, .record_next_actions = false});
  const rkhs::rl::Rollout whole = one.Collect(500, policy);
  std::vector<double> returns;
  Eigen::MatrixXd states(500, 4);
  for (int k = 0; k < 10; ++k) {
    const rkhs::rl::Rollout part = many.Collect(50, policy);
    states.middleRows(50 * k, 50) = part.data.states;
    returns.insert(returns.end(), part.episode_returns.begin(), part.episode_returns.end());
  }
  EXPECT_EQ(states, whole.data.states);
  EXPECT_EQ(returns, whole.episode_returns);
  EXPECT_EQ(many.total_steps(), 500);
  EXPECT_EQ(many.episodes_finished(), static_cast<std::int64_t>(whole.episode_returns.size()));
  // Without continuation every call starts a fresh episode.
  rkhs::rl::RolloutCollector fresh(MakeEnvironment("cartpole"), {.seed = 9, .continue_episodes = false});
  const rkhs::rl::Rollout a = fresh.Collect(5, policy);
  const rkhs::rl::Rollout b = fresh.Collect(5, policy);
  EXPECT_NE(a.data.states.row(4), b.data.states.row(0));
  EXPECT_NE(b.data.states.row(0), a.data.next_states.row(4));
}

TEST(RolloutCollector, BadPoliciesAndProbabilitiesGiveAClearError) {
  rkhs::rl::RolloutCollector c(MakeEnvironment("acrobot"));
  EXPECT_THROW(c.Collect(10, [](const Eigen::VectorXd&, std::mt19937_64&) { return 3; }), Error);
  EXPECT_THROW(c.Collect(0, rkhs::rl::UniformRandomPolicy(3)), Error);
  auto wrong_size = [](const Eigen::VectorXd&) { return Eigen::VectorXd::Constant(2, 0.5); };
  EXPECT_THROW(c.Collect(10, rkhs::rl::UniformRandomPolicy(3), wrong_size), Error);
  auto unnormalised = [](const Eigen::VectorXd&) { return Eigen::VectorXd::Constant(3, 0.5); };
  EXPECT_THROW(c.Collect(10, rkhs::rl::UniformRandomPolicy(3), unnormalised), Error);
  EXPECT_THROW(rkhs::rl::RolloutCollector(nullptr), Error);
}

TEST(BernoulliBandit, OptimalArmRegretAndRewardFrequencies) {
  BernoulliBandit::Options o;
  o.probabilities = {0.1, 0.5, 0.9, 0.3, 0.7};
  BernoulliBandit bandit(o);
  EXPECT_EQ(bandit.optimal_arm(), 2);
  EXPECT_DOUBLE_EQ(bandit.Regret(0), 0.8);
  EXPECT_EQ(bandit.Regret(2), 0.0);
  EXPECT_THROW(bandit.Regret(5), Error);
  // Empirical success rates over 20000 pulls per arm: standard error <= 0.0036; tolerance
  // 5 standard errors (0.018), a false failure rate below 1e-6 per arm.
  bandit.Reset(1);
  double regret = 0.0;
  for (int a = 0; a < 5; ++a) {
    double wins = 0.0;
    for (int t = 0; t < 20000; ++t) {
      wins += bandit.Step(a).reward;
      regret += bandit.last_regret();
      bandit.Reset();
    }
    EXPECT_NEAR(wins / 20000, o.probabilities[static_cast<std::size_t>(a)], 0.018) << "arm " << a;
  }
  EXPECT_NEAR(bandit.cumulative_regret(), regret, 1e-9);
  EXPECT_NEAR(bandit.cumulative_regret(), 20000 * (0.8 + 0.4 + 0.0 + 0.6 + 0.2), 1e-6);
  EXPECT_EQ(bandit.pulls(), 100000);
}

TEST(BernoulliBandit, DrawnProbabilitiesDependOnlyOnTheirSeed) {
  BernoulliBandit::Options o;
  o.probability_seed = 5;
  BernoulliBandit a(o), b(o);
  EXPECT_EQ(a.probabilities(), b.probabilities());
  a.Reset(1);
  b.Reset(2);  // the reward stream's seed does not move the probabilities
  EXPECT_EQ(a.probabilities(), b.probabilities());
  o.probability_seed = 6;
  EXPECT_NE(BernoulliBandit(o).probabilities(), a.probabilities());
  EXPECT_EQ(a.probabilities().size(), 5);
  EXPECT_GE(a.probabilities().minCoeff(), 0.0);
  EXPECT_LT(a.probabilities().maxCoeff(), 1.0);
  EXPECT_EQ(a.Observation(), Eigen::VectorXd::Ones(1));
}

TEST(BernoulliBandit, InvalidProbabilitiesAreRejected) {
  BernoulliBandit::Options o;
  o.probabilities = {0.1, 1.5, 0.2, 0.3, 0.4};
  try {
    BernoulliBandit b(o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("probabilities[1] = 1.5"), std::string::npos) << e.what();
  }
  o.probabilities = {0.5, 0.5};
  EXPECT_THROW(BernoulliBandit{o}, Error);  // 2 entries for num_arms = 5
  EnvOptions e;
  e.num_arms = 1;
  EXPECT_THROW(MakeEnvironment("bandit", e), Error);
  e = EnvOptions{};
  e.num_arms = 3;
  EXPECT_THROW(MakeEnvironment("cartpole", e), Error);  // a bandit option on CartPole
}

}  // namespace
}  // namespace rkhs::envs
