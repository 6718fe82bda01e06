// Tests of the RKHS-PPO trainer: options, rollout semantics (termination vs truncation, episodes
// continuing across iterations, next-state probabilities), determinism across thread counts,
// callbacks, the KL-targeted step inside training, and the bandit case.
#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "rkhs/rl/environment.hpp"
#include "testing/metrics_csv.hpp"

namespace rkhs::policy {
namespace rkhs_ppo_test {

// A corridor: position x in {0, 1, ...}; action 1 moves right, action 0 stays; reward 1 per
// step; terminal when x reaches 3. Truncated (not terminal) after `limit` steps. The
// observation is (x, t) so that every state is distinct and tests can read the episode clock.
class Corridor final : public rl::Environment {
 public:
  explicit Corridor(int limit) : limit_(limit) {
    spec_.name = "corridor";
    spec_.backend = "analytic";
    spec_.obs_dim = 2;
    spec_.obs_low = Eigen::Vector2d(0, 0);
    spec_.obs_high = Eigen::Vector2d(3, limit);
    spec_.num_actions = 2;
    spec_.max_episode_steps = limit;
  }
  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t /*seed*/) override { return Reset(); }
  Eigen::VectorXd Reset() override {
    x_ = 0;
    t_ = 0;
    return Observation();
  }
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override {
    x_ += action;
    ++t_;
    obs = Observation();
    rl::StepOutcome out;
    out.reward = 1.0;
    out.terminated = x_ >= 3;
    out.truncated = !out.terminated && t_ >= limit_;
    return out;
  }
  Eigen::VectorXd state() const override { return Observation(); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& s) override {
    x_ = static_cast<int>(s[0]);
    t_ = static_cast<int>(s[1]);
  }
  Eigen::VectorXd Observation() const override { return Eigen::Vector2d(x_, t_); }
  std::unique_ptr<rkhs::rl::Environment> Clone() const override {
    return std::make_unique<Corridor>(*this);
  }

 private:
  rl::EnvSpec spec_;
  int limit_;
  int x_ = 0, t_ = 0;
};

// Keeps every rollout and record.
class Recorder final : public IterationCallback {
 public:
  CallbackAction OnIteration(const IterationSummary& s) override {
    records.push_back(s);
    return CallbackAction::kContinue;
  }
  void OnRollout(int, const rkhs::base::Transitions& data) override { rollouts.push_back(data); }
  std::vector<IterationSummary> records;
  std::vector<rkhs::base::Transitions> rollouts;
};

RkhsPpo::Options SmallCartPoleOptions(std::uint64_t seed) {
  RkhsPpo::Options o;
  o.seed = seed;
  o.max_iterations = 3;
  o.samples.initial = 200;
  o.eval_every = 1;
  o.eval_episodes = 2;
  return o;
}

// Three iterations of 7 samples (not a divisor of the Corridor's episode lengths: episodes
// straddle iterations) with the delta kernel on unstandardized states, lambda 1e-2, no evaluation.
RkhsPpo::Options SmallDeltaOptions() {
  RkhsPpo::Options o;
  o.max_iterations = 3;
  o.samples.initial = 7;
  o.kernel.type = kernels::KernelType::kDelta;
  o.standardize = Standardization::kNone;
  o.eval_every = 0;
  o.krr.lambda = 1e-2;
  return o;
}

// ---- options --------------------------------------------------------------------------------

TEST(RkhsPpoOptions, DefaultsAreValidAndMatchThePrototype) {
  const RkhsPpo::Options o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  EXPECT_EQ(o.krr.lambda, 1e-4);
  EXPECT_EQ(o.samples.initial, 1000);
  EXPECT_EQ(o.step.scale, 0.3);
  EXPECT_EQ(o.step.power, 0.5);
  EXPECT_EQ(o.kernel.type, kernels::KernelType::kGaussian);
  EXPECT_EQ(o.standardize, Standardization::kPerBatch);
  EXPECT_EQ(o.krr.next_action, eval::NextActionForm::kExpected);
  // The nested Options of the policy module are valid at their defaults too.
  EXPECT_TRUE(SoftmaxPolicy::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(StepSchedule::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(SampleSchedule::Options{}.IsValid(&why)) << why;
}

TEST(RkhsPpoOptions, InvalidOptionsGiveAnErrorNamingTheConfigKey) {
  auto why_of = [](const RkhsPpo::Options& o) {
    std::string why;
    EXPECT_FALSE(o.IsValid(&why));
    EXPECT_THROW(RkhsPpo{o}, Error);
    return why;
  };
  RkhsPpo::Options o;
  o.step.scale = -1.0;
  EXPECT_EQ(why_of(o), "schedule.c = -1: must be > 0");
  o = {};
  o.max_iterations = 0;
  EXPECT_EQ(why_of(o), "training.max_iterations = 0: must be in [1, 10000000]");
  o = {};
  o.krr.lambda = -1.0;
  EXPECT_NE(why_of(o).find("krr.lambda = -1"), std::string::npos) << why_of(o);
  o = {};
  o.eval_episodes = 0;
  EXPECT_EQ(why_of(o), "eval.episodes = 0: must be in [1, 1000000]");
  o = {};
  o.kernel.bandwidth = 0.0;
  EXPECT_NE(why_of(o).find("kernel.bandwidth = 0"), std::string::npos) << why_of(o);
  o = {};
  o.samples.initial = 0;
  EXPECT_EQ(why_of(o), "samples.initial = 0: must be in [1, 10000000]");
  o = {};
  o.samples.rule = SampleRule::kPower;
  o.samples.max_samples = 10;
  EXPECT_EQ(why_of(o), "samples.max_samples = 10: must be >= initial = 1000");
  o = {};
  o.return_threshold = std::numeric_limits<double>::infinity();
  EXPECT_EQ(why_of(o), "training.return_threshold = inf: must be finite or nan");
}

// The default options with each (key, value) set through the schema, in order.
RkhsPpo::Options OptionsWithKeys(
    std::initializer_list<std::pair<const char*, const char*>> key_values) {
  RkhsPpo::Options o;
  for (const auto& [key, value] : key_values) RkhsPpo::Options::Schema().Set(o, key, value);
  return o;
}

TEST(RkhsPpoOptions, TheSchemaSetsEveryKeyByItsConfigPathAndRejectsBadValues) {
  const auto& schema = RkhsPpo::Options::Schema();
  RkhsPpo::Options o = OptionsWithKeys({{"schedule.power", "1.5"},
                                        {"schedule.rule", "kl-target"},
                                        {"kernel.type", "matern32"},
                                        {"krr.solver", "gmres"},
                                        {"krr.gmres_restart", "20"},
                                        {"training.standardize", "first-batch"},
                                        {"policy.representation", "dictionary"},
                                        {"training.continue_episodes", "false"},
                                        {"experiment.seed", "18446744073709551615"}});
  EXPECT_EQ(o.step.power, 1.5);
  EXPECT_EQ(o.step.rule, StepRule::kKlTarget);
  EXPECT_EQ(o.kernel.type, kernels::KernelType::kMatern32);
  EXPECT_EQ(o.krr.solver, eval::SolverType::kGmres);
  EXPECT_EQ(o.krr.gmres_restart, 20);
  EXPECT_EQ(o.standardize, Standardization::kFirstBatch);
  EXPECT_EQ(o.policy.representation, Representation::kDictionary);
  EXPECT_FALSE(o.continue_episodes);
  EXPECT_EQ(o.seed, 18446744073709551615ull);
  // The trainer sets the fit's standardization and seed itself: they are not keys.
  EXPECT_FALSE(schema.Has("krr.standardize"));
  EXPECT_FALSE(schema.Has("krr.seed"));
  auto message = [&](const char* key, const char* value) {
    try {
      schema.Set(o, key, value);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("schedule.power", "abc"), "schedule.power = 'abc': not a number");
  EXPECT_EQ(message("training.max_iterations", "2.5"),
            "training.max_iterations = '2.5': not an integer in range");
  EXPECT_NE(message("no_such_key", "1").find("unknown option 'no_such_key'"), std::string::npos);
  EXPECT_NE(message("kernel.type", "rbf").find("kernel.type = 'rbf': unknown kernel"),
            std::string::npos);
  EXPECT_EQ(message("eval.greedy", "yes"), "eval.greedy = 'yes': expected true or false");
}

TEST(RkhsPpoOptions, ValuesRoundTripExactlyAndDefaultsAreTheTrainersOwn) {
  const auto& schema = RkhsPpo::Options::Schema();
  const RkhsPpo::Options o = OptionsWithKeys({{"schedule.c", "0.1"},
                                              {"krr.lambda", "3e-5"},
                                              {"training.return_threshold", "-100"},
                                              {"samples.rule", "power"}});
  RkhsPpo::Options back;
  for (const auto& [k, v] : schema.Values(o)) schema.Set(back, k, v);
  EXPECT_EQ(schema.Values(back), schema.Values(o));
  EXPECT_EQ(back.step.scale, 0.1);
  EXPECT_EQ(back.krr.lambda, 3e-5);
  // The nested defaults are RKHS-PPO's (lambda 1e-4, expected next action), not the fit's.
  for (const auto& f : schema.Fields()) {
    if (f.key == "krr.lambda") {
      EXPECT_EQ(f.default_text, "0.0001");
    }
    if (f.key == "krr.next_action") {
      EXPECT_EQ(f.default_text, "expected");
    }
    EXPECT_FALSE(f.description.empty()) << f.key;
  }
}

// ---- rollout semantics ------------------------------------------------------------------------

TEST(RkhsPpo, TerminationEndsBootstrappingAndTruncationDoesNot) {
  // Corridor with a 5-step limit: episodes end either terminated (x = 3) or truncated (t = 5).
  RkhsPpo ppo(SmallDeltaOptions());
  Recorder rec;
  ppo.AddCallback(&rec);
  const Summary s = ppo.Train(Corridor(5));
  ASSERT_TRUE(s.usable()) << s.message;
  ASSERT_EQ(rec.rollouts.size(), 3u);
  int terminated = 0, truncated = 0;
  for (size_t k = 0; k < rec.rollouts.size(); ++k) {
    const rkhs::base::Transitions& d = rec.rollouts[k];
    for (Eigen::Index i = 0; i < d.size(); ++i) {
      const bool term = d.next_states(i, 0) >= 3;
      const bool trunc = !term && d.next_states(i, 1) >= 5;
      EXPECT_EQ(d.done[i], term ? 1.0 : 0.0) << "iteration " << k + 1 << " row " << i;
      terminated += term;
      truncated += trunc;
      // pi_k(. | s') is a distribution; within an episode s'_i is the next row's state and the
      // sampled a'_i is the next action actually taken.
      EXPECT_NEAR(d.next_action_probs.row(i).sum(), 1.0, 1e-12);
      if (!term && !trunc && i + 1 < d.size()) {
        EXPECT_EQ(d.states.row(i + 1), d.next_states.row(i));
        EXPECT_EQ(d.actions[i + 1], d.next_actions[i]);
      }
    }
    // Episodes continue across iterations: the next rollout starts where this one stopped.
    if (k + 1 < rec.rollouts.size()) {
      const Eigen::Index last = d.size() - 1;
      const bool ended = d.next_states(last, 0) >= 3 || d.next_states(last, 1) >= 5;
      const Eigen::RowVectorXd expected =
          ended ? Eigen::RowVectorXd::Zero(2) : Eigen::RowVectorXd(d.next_states.row(last));
      EXPECT_EQ(rec.rollouts[k + 1].states.row(0), expected) << "iteration " << k + 2;
    }
  }
  EXPECT_GT(terminated + truncated, 0);
  EXPECT_EQ(s.env_steps, 21);
  int finished = 0;
  for (const auto& r : s.iterations) finished += r.episodes_finished;
  EXPECT_EQ(finished, terminated + truncated);
}

TEST(RkhsPpo, RestartingEpisodesBeginsEveryIterationFromReset) {
  RkhsPpo::Options o = SmallDeltaOptions();
  o.continue_episodes = false;
  RkhsPpo ppo(o);
  Recorder rec;
  ppo.AddCallback(&rec);
  ppo.Train(Corridor(5));
  for (const rkhs::base::Transitions& d : rec.rollouts)
    EXPECT_EQ(d.states.row(0), Eigen::RowVectorXd::Zero(2));
}

// ---- determinism ------------------------------------------------------------------------------

TEST(RkhsPpo, SameSeedGivesBitIdenticalMetricsWithOneAndTwoThreads) {
  const auto env = envs::MakeEnvironment("cartpole");
  auto run = [&](int threads, std::uint64_t seed) {
    omp_set_num_threads(threads);
    RkhsPpo ppo(SmallCartPoleOptions(seed));
    const Summary s = ppo.Train(*env);
    std::string rows;
    for (const auto& r : s.iterations) rows += FormatMetricsRow(r, false) + "\n";
    return rows;
  };
  const int saved = omp_get_max_threads();
  const std::string one = run(1, 7), two = run(2, 7), other = run(2, 8);
  omp_set_num_threads(saved);
  EXPECT_EQ(one, two);
  EXPECT_NE(one, other);  // the seed matters
  std::printf("%s", one.c_str());
}

// ---- callbacks ----------------------------------------------------------------------------------

TEST(RkhsPpo, EarlyStopAndTimeLimitStopTraining) {
  const auto env = envs::MakeEnvironment("cartpole");
  {
    RkhsPpo::Options o = SmallCartPoleOptions(1);
    o.max_iterations = 10;
    RkhsPpo ppo(o);
    EarlyStopOnReturn stop(0.0, 2);  // every finished episode has return >= 1
    ppo.AddCallback(&stop);
    const Summary s = ppo.Train(*env);
    EXPECT_EQ(s.status, TrainingStatus::kStopped);
    EXPECT_EQ(s.iterations.size(), 2u);
    EXPECT_NE(s.message.find("mean_return >= 0"), std::string::npos) << s.message;
    EXPECT_TRUE(s.usable());
  }
  {
    RkhsPpo ppo(SmallCartPoleOptions(1));
    WallTimeLimit limit(1e-9);
    ppo.AddCallback(&limit);
    const Summary s = ppo.Train(*env);
    EXPECT_EQ(s.status, TrainingStatus::kStopped);
    EXPECT_EQ(s.iterations.size(), 1u);
    EXPECT_NE(s.message.find("wall-time limit"), std::string::npos) << s.message;
  }
}

TEST(RkhsPpo, CsvLoggerWritesTheInterfaceColumns) {
  const std::string path = std::string(RKHS_BINARY_DIR) + "/rkhs_ppo_test_metrics.csv";
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo ppo(SmallCartPoleOptions(3));
  Summary s;
  {
    CsvLogger log(path);
    ppo.AddCallback(&log);
    s = ppo.Train(*env);
  }
  std::ifstream in(path);
  std::string header;
  std::getline(in, header);
  rkhs::testing::ExpectPpoMetricsColumns(header);
  int rows = 0;
  for (std::string line; std::getline(in, line);) {
    ++rows;
    EXPECT_EQ(std::count(line.begin(), line.end(), ','),
              std::count(header.begin(), header.end(), ','));
  }
  EXPECT_EQ(rows, static_cast<int>(s.iterations.size()));
  // Every iteration was evaluated (eval_every = 1) and its return is finite.
  for (const auto& r : s.iterations) EXPECT_TRUE(std::isfinite(r.eval_return));
}

// ---- the trainer's numbers ----------------------------------------------------------------------

TEST(RkhsPpo, RkhsNormsAlongKMatchDenseQuadraticForms) {
  // Open problem (b): ||f_{k+1}||_H and ||Q_hat_k||_H along k against c^T K c computed from
  // scratch.
  // With first-batch standardization and a fixed bandwidth every Q_hat_k lives in one RKHS and
  // the exact policy stores the terms Delta_j Q_hat_j in one block, rows appended in order: rows
  // [n (j-1), n j) are Delta_j times Q_hat_j's coefficients, so both norms can be rebuilt.
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallCartPoleOptions(5);
  o.max_iterations = 4;
  o.standardize = Standardization::kFirstBatch;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_EQ(s.iterations.size(), 4u);
  const auto parts = ppo.policy().Expansions();
  ASSERT_EQ(parts.size(), 1u);
  const kernels::KernelExpansion& f = parts[0];
  const Eigen::Index n = o.samples.initial;
  ASSERT_EQ(f.size(), 4 * n);
  for (Eigen::Index k = 0; k < 4; ++k) {
    const auto& r = s.iterations[static_cast<size_t>(k)];
    EXPECT_TRUE(r.policy_rkhs_norm_exact);
    kernels::KernelExpansion head = f, term = f;
    head.centers = f.centers.topRows((k + 1) * n);
    head.center_actions = f.center_actions.head((k + 1) * n);
    head.coefficients = f.coefficients.head((k + 1) * n);
    term.centers = f.centers.middleRows(k * n, n);
    term.center_actions = f.center_actions.segment(k * n, n);
    term.coefficients = f.coefficients.segment(k * n, n) / r.step_size;
    const double f_ref = std::sqrt(head.RkhsNormSquared());
    const double q_ref = std::sqrt(term.RkhsNormSquared());
    // Incremental (<f, h> from the rollout's logits, O(n) per step) against the dense n^2 form:
    // sums of up to 6.4e5 products, relative 1e-8.
    EXPECT_NEAR(r.policy_rkhs_norm, f_ref, 1e-8 * f_ref) << "iteration " << k + 1;
    EXPECT_NEAR(r.q_rkhs_norm, q_ref, 1e-8 * q_ref) << "iteration " << k + 1;
    EXPECT_GT(q_ref, 0.0);
  }
  // Per-batch standardization: each Q_hat_k in its own RKHS, the policy norm flagged approximate.
  o.standardize = Standardization::kPerBatch;
  RkhsPpo per_batch(o);
  const Summary sp = per_batch.Train(*env);
  EXPECT_TRUE(sp.iterations[0].policy_rkhs_norm_exact);
  EXPECT_FALSE(sp.iterations[1].policy_rkhs_norm_exact);
  for (const auto& r : sp.iterations) EXPECT_GT(r.q_rkhs_norm, 0.0);
}

TEST(RkhsPpo, RecordsAreConsistentWithTheirDefinitions) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallCartPoleOptions(4);
  o.return_threshold = 25.0;
  o.standardize = Standardization::kFirstBatch;  // one RKHS: ||f||_H exact, below its bound
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_EQ(s.iterations.size(), 3u);
  EXPECT_TRUE(ppo.policy().rkhs_norm_exact());
  // ||f||_H^2 against the quadratic form over every stored centre, computed from scratch.
  {
    const auto parts = ppo.policy().Expansions();
    ASSERT_EQ(parts.size(), 1u);  // one kernel, one standardizer: one merged block
    const rkhs::kernels::KernelExpansion& f = parts[0];
    const double ref = f.RkhsNormSquared();
    const double norm = ppo.policy().RkhsNorm();
    EXPECT_NEAR(norm * norm, ref, 1e-8 * ref);  // incremental vs direct: sums of 1e5 terms
  }
  for (size_t i = 0; i < s.iterations.size(); ++i) {
    const auto& r = s.iterations[i];
    EXPECT_EQ(r.env_steps, 200 * static_cast<std::int64_t>(i + 1));
    EXPECT_DOUBLE_EQ(r.step_size, 0.3 / std::sqrt(i + 1.0));
    EXPECT_TRUE(r.q_solver_converged);
    EXPECT_LT(r.q_relative_residual, 1e-8);
    EXPECT_EQ(r.num_centers, 200 * static_cast<std::int64_t>(i + 1));  // exact: all centres
    EXPECT_GT(r.kl, 0.0);
    EXPECT_GT(r.policy_rkhs_norm, 0.0);
    EXPECT_LE(r.policy_rkhs_norm, r.policy_rkhs_norm_bound * (1 + 1e-9));
    EXPECT_EQ(r.action_counts[0] + r.action_counts[1], 200);
  }
  EXPECT_NEAR(s.iterations[0].policy_entropy, std::log(2.0), 1e-12);  // pi_1 is uniform
  // Steps to threshold: the first iteration whose mean_return >= 25.
  std::optional<std::int64_t> first;
  for (const auto& r : s.iterations)
    if (!first && r.mean_return >= 25.0) first = r.env_steps;
  EXPECT_EQ(s.steps_to_threshold, first);
  EXPECT_EQ(s.env_steps, 600);
}

TEST(RkhsPpo, EvaluationsAreNotTrainingStepsAndReportTheGreedyPolicyBeside) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallCartPoleOptions(4);
  o.eval_report_greedy = true;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_EQ(s.iterations.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(s.iterations[i].env_steps, 200 * static_cast<std::int64_t>(i + 1));
    EXPECT_TRUE(std::isfinite(s.iterations[i].eval_greedy_return));
  }
  EXPECT_EQ(s.env_steps, 600);
  EXPECT_EQ(s.evaluations, 3);
  EXPECT_EQ(s.eval_episodes, 2);
  EXPECT_FALSE(s.stays_solved.has_value());  // 2 episodes: the criterion does not apply
  EXPECT_EQ(s.final_eval_greedy_return, s.iterations.back().eval_greedy_return);
  EXPECT_EQ(s.iterations.back().eval_greedy_return,
            RkhsPpo::Evaluate(ppo.policy(), *env, 2, o.seed, true));
  // Without the option the column is NaN; eval.greedy and eval.report_greedy together are
  // refused.
  o.eval_report_greedy = false;
  RkhsPpo plain(o);
  EXPECT_TRUE(std::isnan(plain.Train(*env).iterations[0].eval_greedy_return));
  o.eval_report_greedy = true;
  o.eval_greedy = true;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("eval.report_greedy"), std::string::npos) << why;
}

TEST(RkhsPpo, KlTargetedStepsMeetTheTargetDuringTraining) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallCartPoleOptions(5);
  o.step.rule = StepRule::kKlTarget;
  o.step.kl_target = 0.02;
  o.eval_every = 0;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  for (const auto& r : s.iterations) {
    // The acceptance window eps (1 - kl_rtol) <= KL <= eps with kl_rtol = 1e-6.
    EXPECT_LE(r.kl, 0.02);
    EXPECT_GE(r.kl, 0.02 * (1 - 1e-6));
  }
}

TEST(RkhsPpo, DictionaryPolicyKeepsAFixedNumberOfCentres) {
  const auto env = envs::MakeEnvironment("cartpole");
  RkhsPpo::Options o = SmallCartPoleOptions(6);
  o.policy.representation = Representation::kDictionary;
  o.dictionary_size = 50;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_TRUE(s.usable()) << s.message;
  for (const auto& r : s.iterations) {
    EXPECT_EQ(r.num_centers, 100);  // 50 states x 2 actions
    EXPECT_TRUE(std::isfinite(r.compression_sup_error));
    EXPECT_GT(r.compression_sup_error, 0.0);  // 50 of 200 states cannot represent Q_hat exactly
  }
}

TEST(RkhsPpo, BanditTrainerConcentratesOnTheBestArm) {
  envs::EnvOptions eo;
  eo.Set("arm_probabilities", std::vector<double>{0.1, 0.2, 0.9, 0.3, 0.4});
  const auto env = envs::MakeEnvironment("bandit", eo);
  RkhsPpo::Options o;
  o.kernel.type = kernels::KernelType::kDelta;
  o.samples.initial = 20;  // 20 pulls per iteration
  o.max_iterations = 40;
  o.step.scale = 3.0;
  o.eval_every = 0;
  o.seed = 9;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*env);
  ASSERT_TRUE(s.usable()) << s.message;
  // The delta kernel merges every pull of an arm onto one centre: 5 centres in one block.
  EXPECT_EQ(ppo.policy().num_centers(), 5);
  EXPECT_EQ(ppo.policy().num_blocks(), 1);
  Eigen::VectorXd p(5);
  ppo.policy().ProbabilitiesAt(Eigen::VectorXd::Ones(1), p);
  // sum_k Delta_k ~ 3 * 2 sqrt(40) = 38 times a mean-reward gap >= 0.5 makes the logit gap
  // to every other arm > 10: pi(best) > 0.99 unless the Q estimates were badly wrong.
  EXPECT_GT(p[2], 0.99) << p.transpose();
  EXPECT_GT(s.iterations.back().action_counts[2], 15);
  EXPECT_GT(s.iterations.back().mean_reward, 0.6);
}

// ---- off-policy replay, the closed-loop shrink, the importance-weighted bandit estimator ----

TEST(RkhsPpo, AReplayWindowOfOneBatchIsBitIdenticalToTheOnPolicyFit) {
  // W = 0 (every batch) capped at n_k transitions keeps only the current batch, but goes through
  // the window's code path (copy, concatenation): the run must equal the on-policy one bit for bit.
  RkhsPpo::Options on = SmallCartPoleOptions(4);
  RkhsPpo::Options window = on;
  window.replay_batches = 0;
  window.replay_max_transitions = on.samples.initial;
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  RkhsPpo a(on), b(window);
  const Summary sa = a.Train(*env), sb = b.Train(*env);
  ASSERT_TRUE(sa.usable() && sb.usable()) << sa.message << sb.message;
  ASSERT_EQ(sa.iterations.size(), sb.iterations.size());
  for (size_t i = 0; i < sa.iterations.size(); ++i) {
    EXPECT_EQ(FormatMetricsRow(sa.iterations[i], false), FormatMetricsRow(sb.iterations[i], false));
    EXPECT_EQ(sb.iterations[i].fit_samples, on.samples.initial);
  }
  const Eigen::MatrixXd states = Eigen::MatrixXd::Random(20, 4) * 0.1;
  EXPECT_EQ(a.policy().Logits(states), b.policy().Logits(states));
}

TEST(RkhsPpo, ReplayFitsOnTheLastWBatchesWithinTheTransitionCap) {
  RkhsPpo::Options o = SmallCartPoleOptions(2);
  o.max_iterations = 5;
  o.samples.initial = 50;
  o.eval_every = 0;
  o.replay_batches = 3;
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  {
    RkhsPpo ppo(o);
    const Summary s = ppo.Train(*env);
    ASSERT_TRUE(s.usable()) << s.message;
    const std::vector<std::int64_t> expected = {50, 100, 150, 150, 150};
    ASSERT_EQ(s.iterations.size(), expected.size());
    for (size_t k = 0; k < expected.size(); ++k) {
      EXPECT_EQ(s.iterations[k].fit_samples, expected[k]) << "iteration " << k + 1;
      EXPECT_EQ(s.iterations[k].samples, 50);
      EXPECT_LT(s.iterations[k].q_relative_residual, 1e-8);
    }
  }
  o.replay_max_transitions = 120;  // the window keeps two batches (100 <= 120 < 150)
  RkhsPpo capped(o);
  const Summary s = capped.Train(*env);
  ASSERT_TRUE(s.usable()) << s.message;
  const std::vector<std::int64_t> expected = {50, 100, 100, 100, 100};
  for (size_t k = 0; k < expected.size(); ++k)
    EXPECT_EQ(s.iterations[k].fit_samples, expected[k]) << "iteration " << k + 1;
}

TEST(RkhsPpo, SolverBySizeSwitchesFromLuToGmresAndAgreesWithLu) {
  // Replay grows the fit from 60 to 180 transitions: lu up to 100, gmres above. GMRES at its
  // default tolerance matches LU's policy to ~1e-8 relative (the fits differ by the Krylov
  // residual, amplified by the step 0.3 k^-0.5 summed over 3 iterations).
  RkhsPpo::Options o = SmallCartPoleOptions(6);
  o.samples.initial = 60;
  o.eval_every = 0;
  o.replay_batches = 0;
  RkhsPpo lu(o);
  o.solver_by_size = true;
  o.solver_lu_max = 100;
  o.solver_gmres_max = 1000;
  RkhsPpo mixed(o);
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  const Summary sl = lu.Train(*env), sm = mixed.Train(*env);
  ASSERT_TRUE(sl.usable() && sm.usable()) << sl.message << sm.message;
  EXPECT_EQ(sl.iterations[0].q_solver_iterations, sm.iterations[0].q_solver_iterations);
  EXPECT_GT(sm.iterations[1].q_solver_iterations, 1);  // a Krylov solve (LU reports 1)
  const Eigen::MatrixXd states = Eigen::MatrixXd::Random(20, 4) * 0.1;
  const Eigen::MatrixXd fl = lu.policy().Logits(states), fm = mixed.policy().Logits(states);
  EXPECT_LT((fl - fm).cwiseAbs().maxCoeff(), 1e-6 * (1.0 + fl.cwiseAbs().maxCoeff()));
}

TEST(RkhsPpo, TheShrinkingStepFollowsTheFallsOfTheMeanReturn) {
  // Recompute Delta_k = c k^-p 0.5^(falls so far) from the recorded mean returns.
  RkhsPpo::Options o = SmallCartPoleOptions(3);
  o.max_iterations = 12;
  o.samples.initial = 100;
  o.eval_every = 0;
  o.step.scale = 2.0;  // large steps: the return oscillates, so falls happen
  o.shrink_factor = 0.5;
  o.shrink_tolerance = 0.0;
  RkhsPpo ppo(o);
  const Summary s = ppo.Train(*envs::MakeEnvironment("cartpole", envs::EnvOptions{}));
  ASSERT_TRUE(s.usable()) << s.message;
  double best = -std::numeric_limits<double>::infinity(), factor = 1.0;
  int falls = 0;
  for (const auto& r : s.iterations) {
    if (std::isfinite(r.mean_return)) {
      if (r.mean_return < best) {
        factor *= 0.5;
        ++falls;
      }
      best = std::max(best, r.mean_return);
    }
    EXPECT_DOUBLE_EQ(r.step_size, 2.0 / std::sqrt(r.iteration) * factor) << r.iteration;
  }
  EXPECT_GT(falls, 0) << "the test needs at least one fall of the return";
}

TEST(RkhsPpo, ImportanceWeightedBanditEstimateIsUnbiased) {
  // n pulls from a fixed non-uniform pi of Bernoulli arms with known means: each Q_hat(a) is a
  // mean of n i.i.d. terms r [a_i = a] / pi(a) with variance p_a / pi(a) - p_a^2, so it lies
  // within 4.5 standard errors of p_a (a false alarm has probability ~7e-6 per arm).
  const Eigen::VectorXd means = (Eigen::VectorXd(4) << 0.1, 0.5, 0.8, 0.3).finished();
  const Eigen::VectorXd logits = (Eigen::VectorXd(4) << 0.0, 1.0, -1.0, 0.5).finished();
  const Eigen::VectorXd pi = logits.array().exp() / logits.array().exp().sum();
  const int n = 200000;
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  base::Transitions d;
  d.num_actions = 4;
  d.states = Eigen::MatrixXd::Ones(n, 1);
  d.next_states = d.states;
  d.actions.resize(n);
  d.rewards.resize(n);
  d.done = Eigen::VectorXd::Ones(n);
  for (int i = 0; i < n; ++i) {
    double c = u(rng), acc = 0.0;
    int a = 3;
    for (int j = 0; j < 4; ++j)
      if (c < (acc += pi(j))) {
        a = j;
        break;
      }
    d.actions(i) = a;
    d.rewards(i) = u(rng) < means(a) ? 1.0 : 0.0;
  }
  const Eigen::MatrixXd L = logits.transpose().replicate(n, 1);
  kernels::KernelParams delta;
  delta.type = kernels::KernelType::kDelta;
  const kernels::StateActionKernel k(kernels::Kernel(delta), 4);
  const kernels::KernelExpansion q = ImportanceWeightedBanditQ(d, L, k);
  const Eigen::MatrixXd at = q.EvaluateAllActions(Eigen::MatrixXd::Ones(1, 1));
  for (int a = 0; a < 4; ++a) {
    const double se = std::sqrt((means(a) / pi(a) - means(a) * means(a)) / n);
    EXPECT_NEAR(at(0, a), means(a), 4.5 * se) << "arm " << a;
  }
  // Not a bandit: a non-terminal transition is refused, naming the estimator.
  d.done(7) = 0.0;
  EXPECT_THROW(ImportanceWeightedBanditQ(d, L, k), Error);
}

TEST(RkhsPpoOptions, ReplayAndTheImportanceWeightedEstimatorRefuseWhatTheyCannotDo) {
  auto why_of = [](const RkhsPpo::Options& o) {
    std::string why;
    EXPECT_FALSE(o.IsValid(&why));
    return why;
  };
  RkhsPpo::Options o;
  o.replay_batches = 2;
  o.krr.next_action = eval::NextActionForm::kSampled;
  EXPECT_NE(why_of(o).find("samples.replay_batches = 2: replay needs krr.next_action = expected"),
            std::string::npos);
  o = RkhsPpo::Options{};
  o.q_estimator = QEstimator::kImportanceWeighted;
  EXPECT_NE(why_of(o).find("training.q_estimator = importance-weighted: needs kernel.type = delta"),
            std::string::npos);
  o = RkhsPpo::Options{};
  o.shrink_factor = 1.5;
  EXPECT_NE(why_of(o).find("schedule.shrink_factor = 1.5: must be in (0, 1]"), std::string::npos)
      << why_of(o);
  o = RkhsPpo::Options{};
  o.solver_by_size = true;
  o.solver_gmres_max = 10;
  EXPECT_NE(why_of(o).find("training.solver_gmres_max = 10: must be >= training.solver_lu_max"),
            std::string::npos);
}

TEST(RkhsPpo, TheMedianRuleSetsTheBandwidthsFromTheFirstBatch) {
  // Recompute the rule from the recorded first rollout: per-batch standardization of its
  // states, then 0.7 times the per-dimension median pair distance (first 1000 rows).
  RkhsPpo::Options o = SmallCartPoleOptions(5);
  o.eval_every = 0;
  o.bandwidth_rule = BandwidthRule::kMedian;
  o.bandwidth_factor = 0.7;
  RkhsPpo ppo(o);
  Recorder rec;
  ppo.AddCallback(&rec);
  const Summary s = ppo.Train(*envs::MakeEnvironment("cartpole", envs::EnvOptions{}));
  ASSERT_TRUE(s.usable()) << s.message;
  const Eigen::MatrixXd z =
      kernels::Standardizer::Fit(rec.rollouts[0].states).Apply(rec.rollouts[0].states);
  const Eigen::VectorXd expected = 0.7 * kernels::MedianBandwidths(z, 1000);
  ASSERT_EQ(s.bandwidths.size(), 4);
  EXPECT_EQ(s.bandwidths, expected);
  for (int k = 0; k < 4; ++k) EXPECT_GT(s.bandwidths[k], 0.1);  // standardized: O(1) scales
}

TEST(RkhsPpo, RunningStandardizationAfterOneBatchIsTheFirstBatchFit) {
  // After one batch the running moments are the batch's own mean and scale (Chan's merge from
  // zero adds exact zeros), so a one-iteration run equals the first-batch one bit for bit; with
  // more iterations the two differ (the running map moves with the data).
  RkhsPpo::Options first = SmallCartPoleOptions(8);
  first.max_iterations = 1;
  first.standardize = Standardization::kFirstBatch;
  RkhsPpo::Options running = first;
  running.standardize = Standardization::kRunning;
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  RkhsPpo a(first), b(running);
  const Summary sa = a.Train(*env), sb = b.Train(*env);
  ASSERT_TRUE(sa.usable() && sb.usable());
  EXPECT_EQ(FormatMetricsRow(sa.iterations[0], false), FormatMetricsRow(sb.iterations[0], false));
  first.max_iterations = running.max_iterations = 3;
  RkhsPpo c(first), d(running);
  const Summary sc = c.Train(*env), sd = d.Train(*env);
  ASSERT_TRUE(sc.usable() && sd.usable());
  EXPECT_NE(sc.iterations[2].policy_rkhs_norm, sd.iterations[2].policy_rkhs_norm);
}

}  // namespace rkhs_ppo_test
}  // namespace rkhs::policy

namespace rkhs::policy {
namespace rkhs_ppo_test {

// The reward seam of inverse RL: Q_hat is fitted to the rewards the reward function writes,
// while returns stay the environment's.
TEST(RkhsPpoRewardFunction, IdentityReproducesTheRunAndAnotherRewardChangesOnlyTheFit) {
  RkhsPpo::Options o = SmallDeltaOptions();
  RkhsPpo plain(o);
  const Summary a = plain.Train(Corridor(5));
  RkhsPpo same(o);
  int calls = 0;
  same.SetRewardFunction([&](int k, rkhs::base::Transitions& batch) {
    EXPECT_EQ(k, ++calls);
    EXPECT_EQ(batch.rewards.size(), 7);  // the rollout's own rewards, unmodified so far
  });
  const Summary b = same.Train(Corridor(5));
  EXPECT_EQ(calls, 3);
  ASSERT_EQ(a.iterations.size(), b.iterations.size());
  for (size_t k = 0; k < a.iterations.size(); ++k) {
    EXPECT_EQ(a.iterations[k].step_size, b.iterations[k].step_size);
    EXPECT_EQ(a.iterations[k].kl, b.iterations[k].kl);  // bitwise: the same computation
    EXPECT_EQ(a.iterations[k].policy_rkhs_norm, b.iterations[k].policy_rkhs_norm);
  }
  // A constant reward of 5 per step: a different Q_hat (norms differ), the true returns of the
  // first rollout (drawn before any step) and its mean reward identical.
  RkhsPpo other(o);
  Recorder rec;
  other.AddCallback(&rec);
  other.SetRewardFunction(
      [](int, rkhs::base::Transitions& batch) { batch.rewards.setConstant(5.0); });
  const Summary c = other.Train(Corridor(5));
  ASSERT_TRUE(c.usable());
  EXPECT_NE(c.iterations[0].policy_rkhs_norm, a.iterations[0].policy_rkhs_norm);
  EXPECT_EQ(c.iterations[0].mean_reward, a.iterations[0].mean_reward);
  // Callbacks see the environment's rewards (1 per step in the corridor), not the learned ones.
  EXPECT_TRUE((rec.rollouts[0].rewards.array() == 1.0).all());
  // A reward function that returns the wrong size is an error naming the iteration.
  RkhsPpo bad(o);
  bad.SetRewardFunction([](int, rkhs::base::Transitions& batch) { batch.rewards.resize(2); });
  EXPECT_THROW(bad.Train(Corridor(5)), Error);
}

}  // namespace rkhs_ppo_test
}  // namespace rkhs::policy
