// The rollout collector, the Monte-Carlo evaluation, the return tracker and the Bernoulli bandit:
// transitions carry docs/interfaces.md's fields with `done` only for termination, episodes continue
// across Collect calls, statistics add up.
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/bandit.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/callbacks.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/rollout.hpp"
#include "testing/corridor.hpp"
#include "rkhs/rl/training_record.hpp"

namespace rkhs::envs {
namespace rollout_test {

// pi(.|s) for CartPole: a weak logistic policy in theta + theta_dot (nearly random, so that
// episodes end both by termination and by a short time limit).
Eigen::VectorXd CartPoleProbs(const Eigen::VectorXd& obs) {
  const double p1 = 1.0 / (1.0 + std::exp(-(obs(2) + obs(3))));
  return Eigen::Vector2d(1.0 - p1, p1);
}
const rl::ProbabilityPolicy kCartPolePolicy(2, CartPoleProbs);

// A softmax policy with logits linear in the observation: f(s, a) = (2a - 1) w.s.
class LinearLogits final : public rl::StochasticPolicy {
 public:
  int num_actions() const override { return 2; }
  void LogitsAt(const Eigen::Ref<const Eigen::VectorXd>& obs,
                Eigen::Ref<Eigen::VectorXd> logits) const override {
    const double u = 0.3 * obs(0) + 0.5 * obs(1) + 4.0 * obs(2) + 1.0 * obs(3);
    logits << -u, u;
  }
};

TEST(RolloutCollector, TransitionsChainAndDoneMarksOnlyTermination) {
  EnvOptions options;
  options.max_episode_steps = 30;  // short limit: both termination and truncation occur
  rl::RolloutCollector collector(MakeEnvironment("cartpole", options), {.seed = 4});
  const rl::Rollout r = collector.Collect(2000, kCartPolePolicy);
  const base::Transitions& d = r.data;
  ASSERT_EQ(d.size(), 2000);
  d.Validate();  // sizes, finite, probability rows sum to 1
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
  EXPECT_EQ(r.action_counts[0] + r.action_counts[1], 2000);
  EXPECT_EQ(r.action_counts[1], (d.actions.array() == 1).count());
}

TEST(RolloutCollector, EpisodeJStartsFromItsStreamSeedAndEveryActionIsDrawnFromOneStream) {
  // The seeding rule, reproduced by hand: episode j resets with StreamSeed(s, kEpisodes, j),
  // and the actions are inversion draws of one generator seeded StreamSeed(s, kPolicySampling, 0)
  // in the order: a_0, then per step a'_i (= a_{i+1} within an episode), a fresh draw after a
  // reset.
  EnvOptions options;
  options.max_episode_steps = 20;
  const std::uint64_t seed = 11;
  rl::RolloutCollector collector(MakeEnvironment("cartpole", options),
                                 {.seed = seed, .record_logits = true});
  const LinearLogits policy;
  const rl::Rollout r = collector.Collect(300, policy);

  auto env = MakeEnvironment("cartpole", options);
  std::mt19937_64 rng(base::StreamSeed(seed, base::Stream::kPolicySampling, 0));
  Eigen::VectorXd obs, next(4), logits(2), p(2);
  auto draw = [&](const Eigen::VectorXd& s) {
    policy.LogitsAt(s, logits);
    p = logits;
    rl::SoftmaxInPlace(p);
    return base::SampleIndex(p, rng);
  };
  std::uint64_t episode = 0;
  bool fresh = true;
  int action = -1;
  for (Eigen::Index i = 0; i < 300; ++i) {
    if (fresh) {
      obs = env->Reset(base::StreamSeed(seed, base::Stream::kEpisodes, episode++));
      action = draw(obs);
      fresh = false;
    }
    ASSERT_EQ(r.data.states.row(i), obs.transpose()) << i;
    ASSERT_EQ(r.data.actions(i), action) << i;
    policy.LogitsAt(obs, logits);
    ASSERT_EQ(r.logits.row(i), logits.transpose()) << i;
    const rl::StepOutcome out = env->StepInto(action, next);
    const int next_action = draw(next);
    ASSERT_EQ(r.data.next_actions(i), next_action) << i;
    if (out.terminated || out.truncated) {
      fresh = true;
    } else {
      obs = next;
      action = next_action;
    }
  }
  EXPECT_EQ(collector.episodes_started(), static_cast<std::int64_t>(episode));
}

TEST(RolloutCollector, EpisodesContinueAcrossCalls) {
  // Ten calls of 50 steps equal one call of 500 steps (same seed, same policy) when nothing is
  // recorded beyond the transitions: every action is then drawn exactly once, where it is
  // taken, so the two collectors' streams stay aligned across the call boundaries.
  const rl::RolloutCollector::Options lean{
      .seed = 9, .record_next_actions = false, .record_next_action_probs = false};
  rl::RolloutCollector many(MakeEnvironment("cartpole"), lean);
  rl::RolloutCollector one(MakeEnvironment("cartpole"), lean);
  const rl::Rollout whole = one.Collect(500, kCartPolePolicy);
  std::vector<double> returns;
  Eigen::MatrixXd states(500, 4);
  Eigen::VectorXi actions(500);
  for (int k = 0; k < 10; ++k) {
    const rl::Rollout part = many.Collect(50, kCartPolePolicy);
    states.middleRows(50 * k, 50) = part.data.states;
    actions.segment(50 * k, 50) = part.data.actions;
    returns.insert(returns.end(), part.episode_returns.begin(), part.episode_returns.end());
  }
  EXPECT_EQ(states, whole.data.states);
  EXPECT_EQ(actions, whole.data.actions);
  EXPECT_EQ(returns, whole.episode_returns);
  EXPECT_GT(returns.size(), 5u);
  EXPECT_EQ(many.total_steps(), 500);
  EXPECT_EQ(many.episodes_finished(), static_cast<std::int64_t>(whole.episode_returns.size()));
  // Without continuation every call starts a fresh episode.
  rl::RolloutCollector fresh(MakeEnvironment("cartpole"), {.seed = 9, .continue_episodes = false});
  const rl::Rollout a = fresh.Collect(5, kCartPolePolicy);
  const rl::Rollout b = fresh.Collect(5, kCartPolePolicy);
  EXPECT_NE(a.data.states.row(4), b.data.states.row(0));
  EXPECT_NE(b.data.states.row(0), a.data.next_states.row(4));
  EXPECT_EQ(fresh.episodes_started(), 2);
}

TEST(RolloutCollector, BadPoliciesAndProbabilitiesGiveAClearError) {
  rl::RolloutCollector c(MakeEnvironment("acrobot"));
  auto message = [&](int n, const rl::StochasticPolicy& policy) {
    try {
      c.Collect(n, policy);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(message(10, rl::UniformPolicy(2)),
            "rollout: the policy has 2 actions, environment 'acrobot' 3");
  EXPECT_EQ(message(0, rl::UniformPolicy(3)), "num_steps = 0: must be >= 1");
  const rl::ProbabilityPolicy wrong_size(
      3, [](const Eigen::VectorXd&) { return Eigen::VectorXd::Constant(2, 0.5); });
  EXPECT_EQ(message(10, wrong_size),
            "action probabilities have 2 entries: must have num_actions = 3");
  const rl::ProbabilityPolicy unnormalised(
      3, [](const Eigen::VectorXd&) { return Eigen::VectorXd::Constant(3, 0.5); });
  EXPECT_NE(message(10, unnormalised).find("must be non-negative and sum to 1"), std::string::npos);
  EXPECT_THROW(rl::RolloutCollector(nullptr), Error);
  EXPECT_THROW(rl::UniformPolicy(0), Error);
}

TEST(EpsilonMixture, IsTheMixtureWithUniformAndCollectsEveryAction) {
  // A deterministic base (always arm 0 of 4): the mixture's probabilities are (1 - eps) e_0 +
  // eps / 4 exactly, its logits their log, and a collector drawing from it takes arms 1-3 with
  // frequency eps / 4 = 0.075 each (standard error sqrt(0.075 0.925 / 20000) = 0.0019 at
  // n = 20000; tolerance 5 standard errors).
  const rl::ProbabilityPolicy base(
      4, [](const Eigen::VectorXd&) { return Eigen::Vector4d(1.0, 0.0, 0.0, 0.0); });
  const rl::EpsilonMixture mix(base, 0.3);
  const Eigen::VectorXd obs = Eigen::VectorXd::Zero(1);
  Eigen::VectorXd p(4), f(4), q(4);
  mix.ProbabilitiesAt(obs, p);
  EXPECT_DOUBLE_EQ(p(0), 0.7 + 0.075);
  EXPECT_DOUBLE_EQ(p(3), 0.075);
  mix.DistributionAt(obs, f, q);
  EXPECT_TRUE(p.isApprox(q, 1e-15));
  EXPECT_TRUE(rl::Softmax(f.transpose()).transpose().isApprox(p, 1e-14));
  EnvOptions o;
  o.Set("num_arms", 4);
  rl::RolloutCollector c(MakeEnvironment("bandit", o));
  const int n = 20000;
  const rl::Rollout r = c.Collect(n, mix);
  for (int a = 1; a < 4; ++a)
    EXPECT_NEAR(static_cast<double>(r.action_counts[static_cast<size_t>(a)]) / n, 0.075,
                5 * 0.0019);
  EXPECT_THROW(rl::EpsilonMixture(base, 1.5), Error);
  EXPECT_THROW(rl::EpsilonMixture(base, -0.1), Error);
  // epsilon = 0 is the base itself.
  rl::EpsilonMixture(base, 0.0).ProbabilitiesAt(obs, p);
  EXPECT_EQ(p(0), 1.0);
}

TEST(MonteCarloEvaluate, BanditMeanReturnMatchesTheArmProbabilities) {
  // A one-step Bernoulli bandit: the return of an episode is the reward of one pull, so the
  // mean over N episodes estimates sum_a pi(a) p_a = 0.1 0.2 + 0.5 0.3 + 0.9 0.5 = 0.62 with
  // standard error sqrt(0.62 0.38 / N) = 0.0034 at N = 20000; tolerance 5 standard errors.
  EnvOptions o;
  o.Set("num_arms", 3).Set("arm_probabilities", std::vector<double>{0.1, 0.5, 0.9});
  const auto env = MakeEnvironment("bandit", o);
  const rl::ProbabilityPolicy policy(
      3, [](const Eigen::VectorXd&) { return Eigen::Vector3d(0.2, 0.3, 0.5); });
  const rl::EvaluationResult r =
      rl::MonteCarloEvaluate(policy, *env, {.episodes = 20000, .seed = 3});
  ASSERT_EQ(r.returns.size(), 20000u);
  EXPECT_NEAR(r.mean_return, 0.62, 5 * 0.0034);
  // Greedy: always the arm with the largest logit (0.9).
  const rl::EvaluationResult g =
      rl::MonteCarloEvaluate(policy, *env, {.episodes = 20000, .seed = 3, .greedy = true});
  EXPECT_NEAR(g.mean_return, 0.9, 5 * std::sqrt(0.09 / 20000));
  // Common random numbers: the same seed gives the same episodes, another seed others.
  EXPECT_EQ(rl::MonteCarloEvaluate(policy, *env, {.episodes = 50, .seed = 3}).returns,
            std::vector<double>(r.returns.begin(), r.returns.begin() + 50));
  EXPECT_NE(rl::MonteCarloEvaluate(policy, *env, {.episodes = 50, .seed = 4}).returns,
            std::vector<double>(r.returns.begin(), r.returns.begin() + 50));
}

TEST(MonteCarloEvaluate, EpisodesRunOnClonesAndStopAtTheLimitOrTheEnd) {
  EnvOptions o;
  o.max_episode_steps = 0;  // raw CartPole: no time limit, the evaluation's own cut applies
  const auto env = MakeEnvironment("cartpole", o);
  const LinearLogits policy;  // balances well: episodes run into the cut
  const rl::EvaluationResult r = rl::MonteCarloEvaluate(
      policy, *env, {.episodes = 3, .seed = 1, .greedy = true, .max_episode_steps = 700});
  for (std::size_t j = 0; j < 3; ++j) {
    EXPECT_LE(r.lengths[j], 700);
    EXPECT_EQ(r.returns[j], r.lengths[j]);  // +1 per step
  }
  EXPECT_THROW(env->Step(0), Error);  // the environment itself was never reset or stepped
  EXPECT_THROW(rl::MonteCarloEvaluate(policy, *env, {.episodes = 0}), Error);
  EXPECT_THROW(rl::MonteCarloEvaluate(rl::UniformPolicy(3), *env, {}), Error);
}

TEST(ReturnTracker, ThresholdFiguresFollowTheirDefinitions) {
  rl::ReturnTracker t(100.0, 3);
  EXPECT_EQ(t.AddIteration(1, 10, {50, 70}), 60);
  EXPECT_TRUE(std::isnan(t.AddIteration(2, 20, {})));  // no episode ended: skipped below
  EXPECT_EQ(t.AddIteration(3, 30, {120}), 120);        // first reached here
  EXPECT_EQ(t.AddIteration(4, 40, {90}), 90);          // falls back
  EXPECT_EQ(t.AddIteration(5, 50, {100, 110}), 105);   // and stays from here on
  EXPECT_TRUE(std::isnan(t.AddIteration(6, 60, {})));
  EXPECT_EQ(t.iteration_to_threshold(), 3);
  EXPECT_EQ(t.steps_to_threshold(), 30);
  EXPECT_EQ(t.batch_stays_from_iteration(), 5);
  EXPECT_EQ(t.steps_batch_stays(), 50);
  EXPECT_DOUBLE_EQ(t.final_mean_return(), (90.0 + 100.0 + 110.0) / 3);  // the last 3 episodes
  EXPECT_EQ(t.episodes_finished(), 6);
  rl::ReturnTracker none;  // no threshold: nothing is reached
  none.AddIteration(1, 5, {1e9});
  EXPECT_FALSE(none.steps_to_threshold());
  EXPECT_FALSE(none.batch_stays_from_iteration());
  EXPECT_THROW(rl::ReturnTracker(std::numeric_limits<double>::infinity()), Error);
}

// A hand-made iteration record with its evaluation time (as RKHS-PPO's and PPO-clip's have).
struct EvalRecord : rl::TrainingRecord {
  double eval_seconds = 0.0;
};

// Iterations k = 1..n, 100 env steps and 1 s of training each, plus 0.5 s per evaluation;
// evals[k-1] NaN: not evaluated.
std::vector<EvalRecord> EvalRecords(const std::vector<double>& evals) {
  std::vector<EvalRecord> records;
  double wall = 0.0;
  for (std::size_t i = 0; i < evals.size(); ++i) {
    EvalRecord r;
    r.iteration = static_cast<int>(i + 1);
    r.env_steps = 100 * static_cast<std::int64_t>(i + 1);  // training steps only
    r.eval_return = evals[i];
    r.eval_seconds = std::isnan(evals[i]) ? 0.0 : 0.5;
    wall += 1.0 + r.eval_seconds;
    r.wall_seconds = wall;
    records.push_back(r);
  }
  return records;
}

rl::TrainingSummary SummaryOf(const std::vector<double>& evals, int episodes = 100,
                              double threshold = -100.0) {
  rl::TrainingSummary s;
  s.threshold = threshold;
  s.eval_episodes = episodes;
  s.RecordIterations(EvalRecords(evals));
  return s;
}

const double kNan = std::numeric_limits<double>::quiet_NaN();

TEST(SolvedFigures, SolvedAtTheFirstEvaluationAtTheThresholdAndStaysWhenNoneDips) {
  const rl::TrainingSummary s = SummaryOf({kNan, -150, kNan, -100, -90, kNan, -95});
  EXPECT_EQ(s.evaluations, 4);
  EXPECT_EQ(s.iteration_solved, 4);  // -100 >= -100: the first evaluation at the threshold
  EXPECT_EQ(s.steps_to_solved, 400);  // training env steps at iteration 4
  // Training wall time: 4 iterations of 1 s; the two evaluations' 1 s excluded.
  ASSERT_TRUE(s.wall_seconds_to_solved.has_value());
  EXPECT_DOUBLE_EQ(*s.wall_seconds_to_solved, 4.0);
  EXPECT_EQ(s.stays_solved, true);
  EXPECT_EQ(s.final_eval_return, -95);
  EXPECT_TRUE(std::isnan(s.final_eval_greedy_return));
}

TEST(SolvedFigures, ALaterDipMeansNotStayingSolved) {
  // Solved at iteration 2; iteration 4's evaluation dips below; it is back above at the end.
  const rl::TrainingSummary s = SummaryOf({-120, -99, -80, -100.5, -70});
  EXPECT_EQ(s.iteration_solved, 2);
  EXPECT_EQ(s.steps_to_solved, 200);
  EXPECT_EQ(s.stays_solved, false);
  // Never solved: stays_solved is false, not null (the criterion applies).
  const rl::TrainingSummary never = SummaryOf({-300, -200, -101});
  EXPECT_FALSE(never.steps_to_solved.has_value());
  EXPECT_FALSE(never.iteration_solved.has_value());
  EXPECT_EQ(never.stays_solved, false);
  EXPECT_EQ(never.evaluations, 3);
}

TEST(SolvedFigures, NullUnderOneHundredEpisodesWithoutAThresholdOrWithGreedyEvaluation) {
  const std::vector<double> evals{-150, -90, -80};
  for (const rl::TrainingSummary& s :
       {SummaryOf(evals, 99), SummaryOf(evals, 100, kNan), [&] {
          rl::TrainingSummary g;
          g.threshold = -100;
          g.eval_episodes = 100;
          g.eval_greedy = true;  // eval_return of the greedy policy: not Gymnasium's criterion
          g.RecordIterations(EvalRecords(evals));
          return g;
        }()}) {
    EXPECT_FALSE(s.SolvedCriterionApplies());
    EXPECT_FALSE(s.iteration_solved.has_value());
    EXPECT_FALSE(s.steps_to_solved.has_value());
    EXPECT_FALSE(s.wall_seconds_to_solved.has_value());
    EXPECT_FALSE(s.stays_solved.has_value());
    EXPECT_EQ(s.evaluations, 3);  // still counted and reported
    EXPECT_EQ(s.final_eval_return, -80);
  }
  EXPECT_TRUE(SummaryOf(evals, 100).SolvedCriterionApplies());
}

TEST(SolvedFigures, SummaryFieldsCarryTheEvaluationFiguresBesideThePerBatchOnes) {
  rl::TrainingSummary s = SummaryOf({-150, -90, -80});
  auto field = [](const rl::TrainingSummary& t, const std::string& key) {
    for (const auto& [k, v] : rl::TrainingSummaryFields(t, 3))
      if (k == key) return v;
    ADD_FAILURE() << "no key " << key;
    return rl::SummaryValue{};
  };
  EXPECT_EQ(std::get<std::int64_t>(field(s, "steps_to_solved")), 200);
  EXPECT_EQ(std::get<std::int64_t>(field(s, "iteration_solved")), 2);
  EXPECT_EQ(std::get<std::int64_t>(field(s, "eval_episodes")), 100);
  EXPECT_EQ(std::get<std::int64_t>(field(s, "evaluations")), 3);
  EXPECT_EQ(std::get<bool>(field(s, "stays_solved")), true);
  EXPECT_TRUE(std::holds_alternative<std::monostate>(field(s, "final_eval_greedy_return")));
  // The per-batch figures keep their names beside them.
  for (const char* key : {"steps_to_threshold", "iteration_to_threshold",
                          "batch_stays_from_iteration", "steps_batch_stays",
                          "wall_seconds_batch_stays"})
    EXPECT_TRUE(std::holds_alternative<std::monostate>(field(s, key))) << key;
  const rl::TrainingSummary few = SummaryOf({-150, -90, -80}, 10);
  EXPECT_TRUE(std::holds_alternative<std::monostate>(field(few, "stays_solved")));
  EXPECT_TRUE(std::holds_alternative<std::monostate>(field(few, "steps_to_solved")));
  // The greedy evaluation's last finite value.
  std::vector<EvalRecord> records = EvalRecords({-150, -90, -80});
  records[1].eval_greedy_return = -70;
  s.RecordIterations(records);
  EXPECT_EQ(s.final_eval_greedy_return, -70);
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
  e.Set("num_arms", 1);
  EXPECT_THROW(MakeEnvironment("bandit", e), Error);
  e = EnvOptions{};
  e.Set("num_arms", 3);
  EXPECT_THROW(MakeEnvironment("cartpole", e), Error);  // a bandit option on CartPole
}

}  // namespace rollout_test
}  // namespace rkhs::envs

namespace rkhs::rl {
namespace rollout_test {

TEST(RlOptions, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(RolloutCollector::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(EvaluationOptions{}.IsValid(&why)) << why;
  EXPECT_FALSE((EvaluationOptions{.episodes = 0}).IsValid(&why));
  EXPECT_EQ(why, "eval.episodes = 0: must be >= 1");
  EXPECT_FALSE((EvaluationOptions{.max_episode_steps = 0}).IsValid(&why));
  EXPECT_EQ(why, "eval.max_episode_steps = 0: must be >= 1");
}

}  // namespace rollout_test
}  // namespace rkhs::rl

// ---- Monte-Carlo Q against the corridor's closed forms --------------------------------------


namespace rkhs::rl {
namespace rollout_test {

TEST(MonteCarloQ, EqualsTheCorridorsBellmanSolution) {
  testing::Corridor env;  // 5 cells, reward -1 per step, terminal at cell 4
  const double gamma = 0.9;
  // Always right: from cell 1, right reaches the goal in 3 steps, left costs one more step to 0.
  ProbabilityPolicy right(2, [](const Eigen::VectorXd&) { return Eigen::Vector2d(0.0, 1.0); });
  MonteCarloQOptions o;
  o.rollouts = 3;
  o.gamma = gamma;
  Eigen::VectorXd cell(1);
  cell << 1.0;
  const MonteCarloQResult det = MonteCarloQ(right, env, cell, o);
  EXPECT_NEAR(det.q[1], -(1 + gamma + gamma * gamma), 1e-14);
  EXPECT_NEAR(det.q[0], -(1 + gamma + gamma * gamma + gamma * gamma * gamma +
                          gamma * gamma * gamma * gamma), 1e-14);
  EXPECT_LT(det.stderror.maxCoeff(), 1e-14);  // deterministic: every rollout the same
  // The uniform policy: V solves V(c) = -1 + gamma (V(max(c-1, 0)) + V(c+1)) / 2, V(4) = 0, and
  // Q(c, a) = -1 + gamma V(next). Monte Carlo within 4 standard errors.
  ProbabilityPolicy uniform(2, [](const Eigen::VectorXd&) { return Eigen::Vector2d(0.5, 0.5); });
  Eigen::MatrixXd M = Eigen::MatrixXd::Identity(4, 4);
  for (int c = 0; c < 4; ++c) {
    M(c, std::max(c - 1, 0)) -= gamma / 2;
    if (c + 1 < 4) M(c, c + 1) -= gamma / 2;
  }
  const Eigen::VectorXd V = M.lu().solve(Eigen::VectorXd::Constant(4, -1.0));
  o.rollouts = 4000;
  o.seed = 7;
  cell << 2.0;
  const MonteCarloQResult mc = MonteCarloQ(uniform, env, cell, o);
  const double q_left = -1 + gamma * V[1];
  EXPECT_NEAR(mc.q[0], q_left, 4 * mc.stderror[0]) << q_left;
  EXPECT_NEAR(mc.q[1], -1 + gamma * V[3], 4 * mc.stderror[1]);
  EXPECT_GT(mc.stderror.minCoeff(), 0.0);
  o.rollouts = 0;
  EXPECT_THROW(MonteCarloQ(uniform, env, cell, o), Error);
}

}  // namespace rollout_test
}  // namespace rkhs::rl
