// RKHS-PPO's landmark learner on R ranks (RkhsPpo::SetComm, docs/design.md §9), run with
// base::InProcessGroup (R ranks on threads, the collectives of MPI without MPI): the run on
// R = 1, 2, 3 ranks against the one-process run with the same training.collectors, bit for bit
// (every fit's normal equations are summed per collector in collector order, so the reference
// is exact, not a tolerance); a checkpoint written on 2 ranks resumed on 3 and on 1; a rank that
// fails ends every rank with the same error; what cannot run on several ranks is refused on all.
#include <gtest/gtest.h>
#include <omp.h>

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "rkhs/base/comm.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/rollout.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

#include "policy/cartpole_target.hpp"

namespace rkhs::policy {
namespace distributed_ppo_test {

// A short landmark run on CartPole that goes through every distributed step: 5 collectors
// (uneven blocks on 2 and 3 ranks), exploring collection, the state-value baseline, two mirror
// steps per batch, a replay window that evicts, a dictionary that fills and trades atoms, and
// evaluations of 5 episodes (split 1/2/2 over 3 ranks).
RkhsPpo::Options DistributedRun() {
  // 303 transitions: not a multiple of 5, so the first 3 parts are one longer.
  RkhsPpo::Options o = testing::SmallLandmarkCartPoleOptions(7, 5, 303, 120);
  o.landmarks.when_full = WhenFull::kReplace;
  o.replay_max_transitions = 700;
  o.mirror_steps = 2;
  o.eval_every = 1;
  o.eval_episodes = 5;
  o.collectors = 5;
  return o;
}

struct Result {
  Summary summary;
  Eigen::VectorXd coefficients;
};

// Every figure of every iteration, and the policy's coefficients, exactly equal.
void ExpectSameRun(const Result& a, const Result& b, const std::string& what) {
  ASSERT_EQ(a.summary.iterations.size(), b.summary.iterations.size()) << what;
  for (size_t i = 0; i < a.summary.iterations.size(); ++i) {
    const IterationSummary &x = a.summary.iterations[i], &y = b.summary.iterations[i];
    SCOPED_TRACE(what + ", iteration " + std::to_string(x.iteration));
    EXPECT_EQ(x.env_steps, y.env_steps);
    EXPECT_EQ(x.episodes_finished, y.episodes_finished);
    EXPECT_EQ(x.mean_return, y.mean_return);
    EXPECT_EQ(x.mean_reward, y.mean_reward);
    EXPECT_EQ(x.policy_entropy, y.policy_entropy);
    EXPECT_EQ(x.action_counts, y.action_counts);
    EXPECT_EQ(x.fit_samples, y.fit_samples);
    EXPECT_EQ(x.num_centers, y.num_centers);
    EXPECT_EQ(x.atoms_replaced, y.atoms_replaced);
    EXPECT_EQ(x.replacement_kl, y.replacement_kl);
    EXPECT_EQ(x.span_miss_fraction, y.span_miss_fraction);
    EXPECT_EQ(x.span_residual_mean, y.span_residual_mean);
    EXPECT_EQ(x.step_size, y.step_size);
    EXPECT_EQ(x.kl, y.kl);
    EXPECT_EQ(x.q_relative_residual, y.q_relative_residual);
    EXPECT_EQ(x.q_rkhs_norm, y.q_rkhs_norm);
    EXPECT_EQ(x.policy_rkhs_norm, y.policy_rkhs_norm);
    EXPECT_EQ(x.eval_return, y.eval_return);
  }
  ASSERT_EQ(a.coefficients.size(), b.coefficients.size()) << what;
  EXPECT_TRUE((a.coefficients.array() == b.coefficients.array()).all())
      << what << ": " << (a.coefficients - b.coefficients).cwiseAbs().maxCoeff();
}

Result OneProcess(const RkhsPpo::Options& o, const rl::Environment& env) {
  omp_set_num_threads(1);
  RkhsPpo ppo(o);
  Result r;
  r.summary = ppo.Train(env);
  r.coefficients = ppo.policy().Expansions().front().coefficients;
  return r;
}

// The run on `ranks` in-process ranks: every rank's result (rank order). `prepare` sets up each
// rank's trainer (a checkpoint sink, a resume).
std::vector<Result> OnRanks(int ranks, const RkhsPpo::Options& o, const rl::Environment& env,
                            const std::function<void(RkhsPpo&, int rank)>& prepare = nullptr) {
  std::vector<Result> out(static_cast<size_t>(ranks));
  base::InProcessGroup group(ranks);
  group.Run([&](const base::Comm& comm) {
    omp_set_num_threads(1);
    RkhsPpo ppo(o);
    ppo.SetComm(&comm);
    if (prepare) prepare(ppo, comm.rank());
    Result& r = out[static_cast<size_t>(comm.rank())];
    r.summary = ppo.Train(env);
    r.coefficients = ppo.policy().Expansions().front().coefficients;
  });
  return out;
}

TEST(DistributedRkhsPpo, OneTwoAndThreeRanksGiveTheOneProcessRunBitForBit) {
  const auto env = envs::MakeEnvironment("cartpole");
  const RkhsPpo::Options o = DistributedRun();
  const int saved = omp_get_max_threads();
  const Result one = OneProcess(o, *env);
  // The run exercises what it should: the dictionary filled and traded atoms, the replay
  // evicted, the policy moved.
  ASSERT_EQ(one.summary.iterations.size(), 5u);
  int replaced = 0;
  for (const auto& it : one.summary.iterations) replaced += it.atoms_replaced;
  EXPECT_GT(replaced, 0);
  EXPECT_EQ(one.summary.iterations.back().num_centers, 120);
  EXPECT_LT(one.summary.iterations.back().fit_samples, 5 * 303);
  EXPECT_GT(one.coefficients.cwiseAbs().maxCoeff(), 1e-3);
  for (int ranks : {1, 2, 3}) {
    const std::vector<Result> on = OnRanks(ranks, o, *env);
    for (int r = 0; r < ranks; ++r)
      ExpectSameRun(one, on[static_cast<size_t>(r)],
                    std::to_string(ranks) + " ranks, rank " + std::to_string(r));
  }
  omp_set_num_threads(saved);
}

TEST(DistributedRkhsPpo, TheCollectorsChangeTheStreamsAndOneCollectorIsTheRunsOwn) {
  // training.collectors = 1 collects with the run's own streams (the trainer of before: its
  // first batch is the rollout of a collector seeded with the run's seed); 5 collectors
  // collect other episodes.
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = DistributedRun();
  o.max_iterations = 1;
  o.eval_every = 0;
  o.collectors = 1;
  struct Keep : IterationCallback {
    CallbackAction OnIteration(const IterationSummary&) override {
      return CallbackAction::kContinue;
    }
    void OnRollout(int, const base::Transitions& d) override { data = d; }
    base::Transitions data;
  } one, five;
  RkhsPpo a(o);
  a.AddCallback(&one);
  a.Train(*env);
  o.collectors = 5;
  RkhsPpo b(o);
  b.AddCallback(&five);
  b.Train(*env);
  rl::RolloutCollector::Options ro;
  ro.seed = o.seed;
  rl::RolloutCollector own(env->Clone(), ro);
  const SoftmaxPolicy uniform(2, 4);
  const rl::Rollout ref = own.Collect(303, rl::EpsilonMixture(uniform, 0.1));
  EXPECT_EQ(one.data.states, ref.data.states);
  EXPECT_EQ(one.data.actions, ref.data.actions);
  ASSERT_EQ(five.data.size(), 303);
  // Part 2 of 5 (rows 122..182) is collector 2's own rollout of 61 transitions.
  rl::RolloutCollector::Options r2;
  r2.seed = base::StreamSeed(o.seed, base::Stream::kVectorEnvs, 2);
  rl::RolloutCollector second(env->Clone(), r2);
  const rl::Rollout part = second.Collect(61, rl::EpsilonMixture(uniform, 0.1));
  EXPECT_EQ(five.data.states.middleRows(122, 61), part.data.states);
  EXPECT_EQ(five.data.actions.segment(122, 61), part.data.actions);
  EXPECT_NE(five.data.states.topRows(61), ref.data.states.topRows(61));
}

TEST(DistributedRkhsPpo, ACheckpointWrittenOnTwoRanksResumesOnThreeAndOnOne) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = DistributedRun();
  o.checkpoint_every = 2;
  const int saved = omp_get_max_threads();
  const Result whole = OneProcess(o, *env);
  std::string state;
  std::mutex m;
  OnRanks(2, o, *env, [&](RkhsPpo& ppo, int rank) {
    if (rank == 0)
      ppo.SetCheckpointSink([&](int k, const std::string& bytes) {
        std::lock_guard lock(m);
        if (k == 2) state = bytes;
      });
  });
  ASSERT_FALSE(state.empty());
  const std::vector<Result> three = OnRanks(
      3, o, *env, [&](RkhsPpo& ppo, int) { ppo.ResumeFrom(state, "checkpoint of 2 ranks"); });
  // The resumed run's records: the checkpoint's 2, then iterations 3..5 run on 3 ranks.
  for (int r = 0; r < 3; ++r) ExpectSameRun(whole, three[static_cast<size_t>(r)], "3 ranks");
  omp_set_num_threads(1);
  RkhsPpo alone(o);
  alone.ResumeFrom(state, "checkpoint of 2 ranks");
  Result r1;
  r1.summary = alone.Train(*env);
  r1.coefficients = alone.policy().Expansions().front().coefficients;
  ExpectSameRun(whole, r1, "one process");
  omp_set_num_threads(saved);
}

// CartPole whose Reset throws for one episode seed: the first episode of collector `poisoned`.
class PoisonedCartPole final : public rl::Environment {
 public:
  PoisonedCartPole(std::unique_ptr<rl::Environment> inner, std::uint64_t poison)
      : inner_(std::move(inner)), poison_(poison) {}
  const rl::EnvSpec& spec() const override { return inner_->spec(); }
  Eigen::VectorXd Reset(std::uint64_t seed) override {
    if (seed == poison_) throw Error("episode seed " + std::to_string(seed) + " is poisoned");
    return inner_->Reset(seed);
  }
  Eigen::VectorXd Reset() override { return inner_->Reset(); }
  rl::StepOutcome StepInto(int a, Eigen::Ref<Eigen::VectorXd> obs) override {
    return inner_->StepInto(a, obs);
  }
  Eigen::VectorXd state() const override { return inner_->state(); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& s) override { inner_->SetState(s); }
  Eigen::VectorXd Observation() const override { return inner_->Observation(); }
  std::unique_ptr<rl::Environment> Clone() const override {
    return std::make_unique<PoisonedCartPole>(inner_->Clone(), poison_);
  }

 private:
  std::unique_ptr<rl::Environment> inner_;
  std::uint64_t poison_;
};

TEST(DistributedRkhsPpo, AFailingRankEndsEveryRankWithTheSameError) {
  RkhsPpo::Options o = DistributedRun();
  // Collector 4 (rank 2 of 3) fails at its first episode's reset; the other ranks wait in the
  // gather of the rollouts and get the same error instead of hanging.
  const std::uint64_t poison = base::StreamSeed(
      base::StreamSeed(o.seed, base::Stream::kVectorEnvs, 4), base::Stream::kEpisodes, 0);
  const PoisonedCartPole env(envs::MakeEnvironment("cartpole"), poison);
  std::vector<std::string> messages(3);
  std::vector<int> failed(3, -1);
  base::InProcessGroup group(3);
  group.Run([&](const base::Comm& comm) {
    omp_set_num_threads(1);
    RkhsPpo ppo(o);
    ppo.SetComm(&comm);
    try {
      ppo.Train(env);
    } catch (const base::CollectiveError& e) {
      failed[static_cast<size_t>(comm.rank())] = e.failed_rank();
      messages[static_cast<size_t>(comm.rank())] = e.what();
    }
  });
  for (int r = 0; r < 3; ++r) {
    EXPECT_EQ(failed[static_cast<size_t>(r)], 2) << "rank " << r;
    EXPECT_EQ(messages[static_cast<size_t>(r)],
              "rank 2: episode seed " + std::to_string(poison) + " is poisoned");
  }
}

TEST(DistributedRkhsPpo, WhatCannotRunOnSeveralRanksIsRefusedOnEveryRank) {
  const auto env = envs::MakeEnvironment("cartpole");
  auto refusal = [&](const RkhsPpo::Options& o) {
    std::vector<std::string> messages(2);
    base::InProcessGroup group(2);
    group.Run([&](const base::Comm& comm) {
      RkhsPpo ppo(o);
      ppo.SetComm(&comm);
      try {
        ppo.Train(*env);
      } catch (const Error& e) {
        messages[static_cast<size_t>(comm.rank())] = e.what();
      }
    });
    EXPECT_EQ(messages[0], messages[1]);
    return messages[0];
  };
  RkhsPpo::Options o = DistributedRun();
  o.collectors = 1;
  EXPECT_NE(refusal(o).find("training.collectors = 1: needs at least one collector per rank"),
            std::string::npos)
      << refusal(o);
  o = DistributedRun();
  o.policy.representation = Representation::kExact;
  o.q_baseline = QBaseline::kNone;
  o.mirror_steps = 1;
  o.behavior_epsilon = 0.0;
  EXPECT_NE(refusal(o).find("policy.representation = exact"), std::string::npos) << refusal(o);
}

TEST(MonteCarloEvaluate, ARangeOfEpisodesIsThoseEpisodesOfTheWholeEvaluation) {
  // Episode j is seeded by its index: episodes 2..4 alone are the last three of 0..4.
  const auto env = envs::MakeEnvironment("cartpole");
  const SoftmaxPolicy uniform(2, 4);
  rl::EvaluationOptions all;
  all.episodes = 5;
  all.seed = 3;
  rl::EvaluationOptions tail = all;
  tail.first_episode = 2;
  tail.episodes = 3;
  const rl::EvaluationResult a = rl::MonteCarloEvaluate(uniform, *env, all);
  const rl::EvaluationResult b = rl::MonteCarloEvaluate(uniform, *env, tail);
  ASSERT_EQ(b.returns.size(), 3u);
  for (int j = 0; j < 3; ++j)
    EXPECT_EQ(b.returns[static_cast<size_t>(j)], a.returns[static_cast<size_t>(j) + 2]);
  EXPECT_NE(a.returns[0], a.returns[2]);  // the episodes differ (uniform policy: ~20 steps)
  tail.first_episode = -1;
  EXPECT_THROW(rl::MonteCarloEvaluate(uniform, *env, tail), Error);
}

}  // namespace distributed_ppo_test
}  // namespace rkhs::policy
