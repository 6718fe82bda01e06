// The registry of experiment kinds: configs name their kind, "ppo" is the default, unknown kinds
// are refused naming the known ones, and every kind's --print-defaults text resolves as a config.
#include "rkhs/experiments/experiment_kind.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "experiments/kind_run.hpp"
#include "policy/cartpole_target.hpp"
#include "testing/errors.hpp"
#include "testing/metrics_csv.hpp"
#include "testing/temp_dir.hpp"

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/irl_continuous_experiment.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/experiments/ppo_experiment.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/policy/softmax_policy.hpp"
#include "rkhs/reference/garnet_reference.hpp"
#include "rkhs/rl/evaluation.hpp"
#include "rkhs/rl/policy_file.hpp"

namespace rkhs::experiments {
namespace experiment_kind_test {

using testing::ErrorOf;

// The tests that train with targets/cartpole_box2d.toml's settings take them from
// testing::CartPoleTargetOptions; here they are checked against the committed file, key by key.
TEST(TargetConfigs, TheCartPoleFixtureIsTheCommittedTargetConfig) {
  toml::table config = toml::parse_file(std::string(RKHS_SOURCE_DIR) +
                                        "/experiments/configs/targets/cartpole_box2d.toml");
  config.erase("sweep");  // the seeds; the fixture's is 0
  const PpoRunConfig run = ResolvePpoConfig(config);
  EXPECT_EQ(run.env.backend, "box2d");
  const auto& schema = policy::RkhsPpo::Options::Schema();
  const auto committed = schema.Values(run.options);
  const auto fixture = schema.Values(testing::CartPoleTargetOptions());
  ASSERT_EQ(committed.size(), fixture.size());
  for (std::size_t i = 0; i < committed.size(); ++i)
    EXPECT_EQ(committed[i], fixture[i]) << "key " << committed[i].first;
}

TEST(ExperimentKind, AConfigWithoutAKindIsPpo) {
  const toml::table config =
      toml::parse("[experiment]\nname = \"x\"\n[env]\nname = \"cartpole\"\n");
  EXPECT_EQ(KindOfConfig(config).name, "ppo");
  EXPECT_EQ(kDefaultExperimentKind, "ppo");
  // The resolved config records the kind, so a resolved config names it explicitly.
  const toml::table resolved = KindOfConfig(config).driver.resolve(config);
  ASSERT_NE(resolved.at_path("experiment.kind").as_string(), nullptr);
  EXPECT_EQ(resolved.at_path("experiment.kind").as_string()->get(), "ppo");
  EXPECT_EQ(KindOfConfig(resolved).name, "ppo");
}

TEST(ExperimentKind, UnknownAndMalformedKindsAreRefusedNamingTheKey) {
  // The built-in kinds come first, in the table's order; the message lists every registered
  // kind (this executable also registers the toy kind of toy_kind_test.cpp).
  const std::vector<std::string> names = ExperimentKindNames();
  ASSERT_GE(names.size(), 12u);
  EXPECT_EQ(
      std::vector<std::string>(names.begin(), names.begin() + 12),
      (std::vector<std::string>{"ppo", "irl-tabular", "ppo-clip", "trpo", "itrpo", "reps", "more",
                                "improvement-bounds", "implicit-trust-vi", "sample-complexity",
                                "irl-continuous", "chain-mirror-descent"}));
  EXPECT_EQ(ErrorOf([] { FindExperimentKind("irl-magic"); }),
            "experiment.kind = 'irl-magic': unknown experiment kind (known: " +
                base::JoinAlternatives(names) + ")");
  EXPECT_EQ(ErrorOf([] { KindOfConfig(toml::parse("[experiment]\nkind = 3\n")); }),
            "config key 'experiment.kind': expected a string");
  // The ppo driver refuses a config of another kind handed to it directly.
  const toml::table other =
      toml::parse("[experiment]\nkind = \"reps\"\nname = \"x\"\n[env]\nname = \"cartpole\"\n");
  EXPECT_NE(
      ErrorOf([&] { FindExperimentKind("ppo").driver.resolve(other); }).find("experiment.kind"),
      std::string::npos);
}

TEST(ExperimentKind, EveryKindsDefaultsResolveAsAConfig) {
  ASSERT_FALSE(ExperimentKinds().empty());
  for (const ExperimentKind& kind : ExperimentKinds()) {
    SCOPED_TRACE(kind.name);
    EXPECT_FALSE(kind.description.empty());
    ASSERT_TRUE(kind.default_config);
    const toml::table defaults = toml::parse(kind.default_config());
    EXPECT_EQ(KindOfConfig(defaults).name, kind.name);
    EXPECT_NO_THROW(kind.driver.resolve(defaults));
  }
}

// One irl-tabular run on the two-state case: the config resolves strictly (a typo'd key and a bad
// rule are named), metrics.csv holds iterations 0..N with gap = G - G*, the gap at the start is
// G(0) - G* = log 2 - 0.346631650404876 (closed form and an independent SciPy minimum, see
// tests/irl/dual_test.cpp), and the functional update at eps = 0.5 reaches 1e-8.
TEST(ExperimentKind, IrlTabularRunRecordsTheGapPerIteration) {
  const ExperimentKind& kind = FindExperimentKind("irl-tabular");
  const toml::table config = kind_testing::KindConfig("irl-tabular", R"(
[start]
scale = 0.0
[search]
best_step = false
[update]
rule = "functional"
step = 0.5
iterations = 30
)");
  rkhs::testing::TempDir dir("irl_kind");
  const auto [resolved, summary] = kind_testing::ResolveAndExecute(kind, config, dir.path());
  EXPECT_EQ(resolved.at_path("mdp.instance").value_or(std::string()), "kakade");
  EXPECT_NEAR(summary.at("g_star").get<double>(), 0.346631650404876, 1e-12);
  ASSERT_TRUE(summary.at("iterations_to_tol").is_number()) << summary.dump();
  EXPECT_EQ(summary.at("iterations_to_tol").get<int>(), 16);  // as `rkhs irl converge` prints
  std::ifstream csv(dir.File("metrics.csv"));
  std::string header, first;
  std::getline(csv, header);
  std::getline(csv, first);
  EXPECT_EQ(header, "iteration,dual,gap,gradient_norm,step,kl,wall_seconds");
  const double gap0 = std::stod(first.substr(first.find(',', first.find(',') + 1) + 1));
  EXPECT_NEAR(gap0, std::log(2.0) - 0.346631650404876, 1e-12);
  int rows = 1;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 31);

  toml::table typo = config;
  typo.at_path("update").as_table()->insert("stepp", 0.5);
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(typo); }).find("update.stepp"), std::string::npos);
  toml::table bad = config;
  bad.at_path("update").as_table()->insert_or_assign("rule", "sideways");
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad); }).find("sideways"), std::string::npos);
}

}  // namespace experiment_kind_test
}  // namespace rkhs::experiments

namespace rkhs::experiments {
namespace experiment_kind_test {

// One short ppo-clip run through its driver: the config resolves strictly (a typo'd key and a bad
// value are named with their section), metrics.csv carries the ppo kind's columns first and one
// row per iteration with env_steps = k x 4 x 128, and the summary's env_steps match the budget.
using testing::ErrorOf;

TEST(ExperimentKind, PpoClipRunWritesThePpoColumnsAndRefusesBadKeys) {
  const ExperimentKind& kind = FindExperimentKind("ppo-clip");
  const toml::table config = kind_testing::KindConfig("ppo-clip", R"(
seed = 3
[env]
name = "cartpole"
[ppo_clip]
total_timesteps = 1536
)");
  rkhs::testing::TempDir dir("ppo_clip_kind");
  const auto [resolved, summary] = kind_testing::ResolveAndExecute(kind, config, dir.path());
  EXPECT_EQ(resolved.at_path("ppo_clip.num_envs").value_or(0), 4);
  EXPECT_EQ(resolved.at_path("experiment.seed").value_or(-1), 3);
  kind_testing::ExpectCompleted(summary, 1536, 3);
  const rkhs::testing::MetricsCsv csv = rkhs::testing::ReadPpoMetricsCsv(dir.File("metrics.csv"));
  ASSERT_EQ(csv.rows.size(), 3u);
  for (std::size_t k = 1; k <= csv.rows.size(); ++k) {
    EXPECT_EQ(csv.rows[k - 1][0], std::to_string(k));
    EXPECT_EQ(csv.rows[k - 1][1], std::to_string(512 * k));
  }

  kind_testing::ExpectRefused(kind, "[env]\nname = \"cartpole\"\n[ppo_clip]\nclip_cof = 0.2\n",
                              "'ppo_clip.clip_cof': unknown key");
  kind_testing::ExpectRefused(kind, "[env]\nname = \"cartpole\"\n[ppo_clip]\nnum_minibatches = 3\n",
                              "config key 'ppo_clip.num_minibatches' = 3: must divide");
  const toml::table no_threshold = toml::parse(
      "[experiment]\nkind = \"ppo-clip\"\nname = \"t\"\n[env]\nname = \"bandit\"\n"
      "[training]\nstop_patience = 2\n[ppo_clip]\ntotal_timesteps = 512\n");
  EXPECT_NE(ErrorOf([&] {
              kind.driver.execute(kind.driver.resolve(no_threshold), dir.path());
            }).find("training.stop_patience"),
            std::string::npos);
}

// training.stop_on_eval: the stop counts the evaluations, not the training means. With a
// threshold every CartPole return passes (-1), patience 1 and an evaluation every 2nd iteration,
// the training-mean rule stops after iteration 1 and the evaluation rule after iteration 2 (the
// first evaluation); without evaluations the option is refused, naming both keys.
TEST(ExperimentKind, PpoClipStopOnEvalCountsTheEvaluations) {
  const ExperimentKind& kind = FindExperimentKind("ppo-clip");
  const std::string body =
      "[env]\nname = \"cartpole\"\n[ppo_clip]\ntotal_timesteps = 2048\nreturn_threshold = -1.0\n"
      "eval_every = 2\neval_episodes = 2\n[training]\nstop_patience = 1\n";
  rkhs::testing::TempDir dir("ppo_clip_stop_on_eval");
  std::filesystem::create_directories(dir.File("mean"));
  std::filesystem::create_directories(dir.File("eval"));
  const nlohmann::json on_mean =
      kind_testing::ResolveAndExecute(kind, kind_testing::KindConfig("ppo-clip", body),
                                      dir.File("mean"))
          .summary;
  const nlohmann::json on_eval =
      kind_testing::ResolveAndExecute(
          kind, kind_testing::KindConfig("ppo-clip", body + "stop_on_eval = true\n"),
          dir.File("eval"))
          .summary;
  EXPECT_EQ(on_mean.at("iterations").get<int>(), 1);
  EXPECT_EQ(on_eval.at("iterations").get<int>(), 2);
  EXPECT_EQ(on_eval.at("env_steps").get<int>(), 1024);
  EXPECT_EQ(on_mean.at("training_status").get<std::string>(), "stopped");
  EXPECT_EQ(on_eval.at("training_status").get<std::string>(), "stopped");
  kind_testing::ExpectRefused(
      kind, "[env]\nname = \"cartpole\"\n[training]\nstop_patience = 1\nstop_on_eval = true\n",
      "config key 'training.stop_on_eval' = true: needs ppo_clip.eval_every >= 1");
}

}  // namespace experiment_kind_test
}  // namespace rkhs::experiments

namespace rkhs::experiments {
namespace experiment_kind_test {

// One sample-complexity run on a Garnet MDP with the delta kernel against an independent
// reference: with lambda ~ 0 the tabular fixed-point KRR is the certainty-equivalence (tabular
// LSTD) solution Q_hat = r + gamma P_hat pi Q_hat of the empirical model, rebuilt here from the
// same documented streams (training sample StreamSeed(seed, kReferenceSample, 0), test sample
// kReferenceTest) and solved by a dense LU; its L2 error on the test draws and its sup error over
// every (s, a) must equal the run's. Tolerance 1e-6: lambda n / count ~ 1e-10 * 1000 / 100 =
// 1e-9 relative bias, and round-off of the two LUs (cond ~ 1 / (1 - gamma) = 10).
TEST(ExperimentKind, SampleComplexityTabularClosedFormIsCertaintyEquivalence) {
  const ExperimentKind& kind = FindExperimentKind("sample-complexity");
  const toml::table config = kind_testing::KindConfig("sample-complexity", R"(
seed = 3
[problem]
type = "garnet"
[garnet]
states = 5
actions = 2
branching = 3
mdp_seed = 5
[sample]
n = 1000
test_samples = 500
[kernel]
type = "delta"
[rate]
regime = "tabular"
lambda_rule = "fixed"
lambda_scale = 1e-10
[kgd]
enabled = false
)");
  rkhs::testing::TempDir dir("sc_kind");
  const nlohmann::json summary = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
  const auto& closed = summary.at("estimators").at("closed_form");
  ASSERT_EQ(closed.at("termination").get<std::string>(), "converged") << summary.dump();

  reference::GarnetReferenceOptions go;
  go.mdp.num_states = 5;
  go.mdp.num_actions = 2;
  go.mdp.branching = 3;
  go.mdp.seed = 5;
  const reference::GarnetReference problem(go);
  std::mt19937_64 train_rng =
      base::MakeGenerator(base::StreamSeed(3, base::Stream::kReferenceSample, 0));
  std::mt19937_64 test_rng =
      base::MakeGenerator(base::StreamSeed(3, base::Stream::kReferenceTest, 0));
  const base::Transitions train = problem.Sample(1000, train_rng);
  const base::Transitions test = problem.Sample(500, test_rng);
  // Empirical model: M Q = b with M = diag(count) - gamma sum_i e_{w_i} (pi(.|s'_i) on s'_i)^T.
  const int S = 5, A = 2, SA = S * A;
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(SA, SA);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(SA);
  for (Eigen::Index i = 0; i < train.size(); ++i) {
    const int w = static_cast<int>(train.states(i, 0)) * A + train.actions(i);
    const int next = static_cast<int>(train.next_states(i, 0));
    M(w, w) += 1.0;
    b(w) += train.rewards(i);
    for (int a = 0; a < A; ++a) M(w, next * A + a) -= 0.9 * train.next_action_probs(i, a);
  }
  const Eigen::VectorXd q_hat = M.partialPivLu().solve(b);
  double sq = 0.0;
  for (Eigen::Index i = 0; i < test.size(); ++i) {
    const int s = static_cast<int>(test.states(i, 0));
    const double e = q_hat(s * A + test.actions(i)) - problem.q()(s, test.actions(i));
    sq += e * e;
  }
  double sup = 0.0;
  for (int s = 0; s < S; ++s)
    for (int a = 0; a < A; ++a) sup = std::max(sup, std::abs(q_hat(s * A + a) - problem.q()(s, a)));
  EXPECT_NEAR(closed.at("l2_error").get<double>(), std::sqrt(sq / 500.0), 1e-6);
  EXPECT_NEAR(closed.at("linf_error").get<double>(), sup, 1e-6);
  EXPECT_GT(sup, 1e-3);  // a real statistical error, not a degenerate zero
  EXPECT_DOUBLE_EQ(summary.at("theory_slope").get<double>(), -0.5);

  toml::table bad = config;
  bad.at_path("sample").as_table()->insert_or_assign("n", 0);
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad); }).find("sample.n"), std::string::npos);
}

}  // namespace experiment_kind_test
}  // namespace rkhs::experiments

namespace rkhs::experiments {
namespace experiment_kind_test {

using testing::ErrorOf;

// The second reference problem through the kind: the Sobolev theory takes s = 3/2 from the
// kinked chain's Q^pi (not the Matern-3/2 kernel's order 2), the sup error's place is recorded
// on the grid, the finite version runs with the delta kernel, and a bad key is named.
TEST(ExperimentKind, SampleComplexityOnTheKinkedChainTakesItsSmoothnessAndRecordsTheSupsPlace) {
  const ExperimentKind& kind = FindExperimentKind("sample-complexity");
  const toml::table config = kind_testing::KindConfig("sample-complexity", R"(
seed = 1
[problem]
type = "kinked-chain"
[sample]
n = 256
test_samples = 500
)" + std::string(kind_testing::kSobolevMatern32Tables));
  rkhs::testing::TempDir dir("sc_kinked");
  const nlohmann::json summary = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
  EXPECT_EQ(summary.at("problem").get<std::string>().rfind("kinked chain gamma=0.9", 0), 0u);
  EXPECT_DOUBLE_EQ(summary.at("smoothness").get<double>(), 1.5);
  EXPECT_DOUBLE_EQ(summary.at("kernel_order").get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(summary.at("theory_slope").get<double>(), -0.375);  // -s / (2 s + 1)
  const auto& closed = summary.at("estimators").at("closed_form");
  ASSERT_EQ(closed.at("termination").get<std::string>(), "converged") << summary.dump();
  const auto where = closed.at("linf_state").get<std::vector<double>>();
  ASSERT_EQ(where.size(), 1u);
  EXPECT_GE(where[0], 0.0);
  EXPECT_LE(where[0], 1.0);
  EXPECT_GE(closed.at("linf_error").get<double>(), closed.at("l2_error").get<double>());

  toml::table finite = config;
  finite.insert_or_assign("kinked_chain", toml::table{{"states", 21}});
  finite.at_path("kernel").as_table()->insert_or_assign("type", "delta");
  finite.at_path("rate").as_table()->insert_or_assign("regime", "tabular");
  rkhs::testing::TempDir dir2("sc_kinked_finite");
  const nlohmann::json fs = kind_testing::ResolveAndExecute(kind, finite, dir2.path()).summary;
  EXPECT_EQ(fs.at("problem").get<std::string>().rfind("kinked chain (finite) S=21", 0), 0u);
  EXPECT_EQ(fs.at("estimators").at("closed_form").at("termination").get<std::string>(),
            "converged");

  toml::table bad = config;
  bad.insert_or_assign("kinked_chain", toml::table{{"policy_width", 0.0}});
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad); }).find("kinked_chain.policy_width"),
            std::string::npos);
}

// One short irl-continuous run on analytic CartPole from a demonstration file written as `rkhs irl
// demos` writes it (here: 3 episodes of the uniform policy): the config resolves, metrics.csv has
// one row per IRL iteration with the issue's columns, and summary.json the reference returns.
TEST(ExperimentKind, IrlContinuousRunRecordsOneRowPerIrlIteration) {
  rkhs::testing::TempDir dir("irl_continuous_kind");
  const auto env = rkhs::envs::MakeEnvironment("cartpole", rkhs::envs::EnvOptions{});
  const rkhs::policy::SoftmaxPolicy uniform(env->spec().num_actions, env->spec().obs_dim);
  const rkhs::irl::Demonstrations demos = rkhs::irl::RecordEpisodes(uniform, *env, 3, 5);
  const std::string csv = (dir.path() / "demos.csv").string();
  WriteDemos(csv, demos, "test demonstrations", nlohmann::json::object());
  // The file reads back as docs/interfaces.md's CSV (comment lines skipped), row for row.
  EXPECT_EQ(rkhs::base::ReadTransitionsCsv(csv).size(), demos.data.size());

  const ExperimentKind& kind = FindExperimentKind("irl-continuous");
  toml::table config = kind_testing::KindConfig("irl-continuous", R"(
[env]
name = "cartpole"
[irl]
update = "airl"
ppo_iterations = 2
[discriminator]
landmarks = 40
l2_points = 2
[samples]
initial = 150
[training]
max_iterations = 4
[eval]
every = 0
)");
  config.insert("demos", toml::table{{"path", csv}, {"episodes", 2}});
  const nlohmann::json summary = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
  EXPECT_EQ(summary["irl_iterations"], 2);
  EXPECT_EQ(summary["demo_episodes"], 2);
  EXPECT_NEAR(summary["expert_return"].get<double>(),
              0.5 * (demos.episode_returns[0] + demos.episode_returns[1]), 1e-12);
  EXPECT_EQ(summary["update"], "airl");
  std::ifstream metrics(dir.path() / "metrics.csv");
  std::string header, line;
  std::getline(metrics, header);
  for (const char* column : {"true_return", "disc_log_loss", "kl", "reward_rkhs_norm"})
    EXPECT_NE(header.find(column), std::string::npos) << column;
  int rows = 0;
  while (std::getline(metrics, line)) ++rows;
  EXPECT_EQ(rows, 2);
  // A missing demonstrations file is refused naming the key.
  config.insert_or_assign("demos", toml::table{{"path", (dir.path() / "none.csv").string()}});
  EXPECT_NE(ErrorOf([&] {
              kind.driver.execute(kind.driver.resolve(config), dir.path());
            }).find("demos.path"),
            std::string::npos);
}


// With demos.expert_policy the expert's return is its policy file evaluated as the learner is:
// eval.episodes episodes with the run's seed (the same episode seeds), recomputed here with
// rl::MonteCarloEvaluate on the loaded file; the demonstrations' mean stays as demos_return. A
// file for another environment and a missing file are refused naming the key.
TEST(ExperimentKind, IrlContinuousEvaluatesTheExpertPolicyFileAsTheLearnerIsEvaluated) {
  rkhs::testing::TempDir dir("irl_continuous_expert");
  const auto env = rkhs::envs::MakeEnvironment("cartpole", rkhs::envs::EnvOptions{});
  const rkhs::policy::SoftmaxPolicy uniform(env->spec().num_actions, env->spec().obs_dim);
  const rkhs::irl::Demonstrations demos = rkhs::irl::RecordEpisodes(uniform, *env, 3, 5);
  const std::string csv = (dir.path() / "demos.csv").string();
  WriteDemos(csv, demos, "test demonstrations", nlohmann::json::object());
  // A linear softmax policy (PPO-clip's MLP without hidden layers) that is far from uniform.
  const auto linear_policy = [&](const std::string& path, int obs_dim) {
    rl::PolicyFile f;
    f.kind = "ppo-clip-mlp";
    f.num_actions = 2;
    f.obs_dim = obs_dim;
    f.policy_json = R"({"sizes": [)" + std::to_string(obs_dim) + R"(, 2], "activation": "tanh"})";
    Eigen::MatrixXd params(2 * obs_dim + 2, 1);
    for (Eigen::Index i = 0; i < params.rows(); ++i) params(i, 0) = 3.0 * std::sin(1.0 + i);
    f.arrays.push_back({"params", params});
    rl::SavePolicyFile(path, f);
  };
  const std::string expert = dir.File("expert.bin");
  linear_policy(expert, 4);

  const ExperimentKind& kind = FindExperimentKind("irl-continuous");
  toml::table config = kind_testing::KindConfig("irl-continuous", R"(
seed = 3
[env]
name = "cartpole"
[irl]
ppo_iterations = 1
[discriminator]
landmarks = 20
l2_points = 1
[samples]
initial = 100
[training]
max_iterations = 1
[eval]
every = 0
episodes = 7
)");
  config.insert("demos", toml::table{{"path", csv}, {"episodes", 3}, {"expert_policy", expert}});
  const nlohmann::json summary = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
  const OpenedPolicy opened = OpenPolicyFile(expert, "cartpole", "analytic");
  rl::EvaluationOptions eo;
  eo.episodes = 7;
  eo.seed = 3;
  eo.max_episode_steps = rkhs::policy::RkhsPpo::Options{}.eval_max_episode_steps;
  const double expected = rl::MonteCarloEvaluate(*opened.policy, *env, eo).mean_return;
  EXPECT_EQ(summary.at("expert_return").get<double>(), expected);
  EXPECT_NEAR(summary.at("demos_return").get<double>(), demos.MeanReturn(), 1e-12);
  EXPECT_NE(expected, demos.MeanReturn());  // the check can tell the two apart
  EXPECT_EQ(summary.at("expert_policy").get<std::string>(), expert);

  const std::string acrobot_sized = dir.File("six.bin");
  linear_policy(acrobot_sized, 6);
  for (const std::string& bad : {acrobot_sized, dir.File("none.bin")}) {
    config.insert_or_assign("demos",
                            toml::table{{"path", csv}, {"episodes", 3}, {"expert_policy", bad}});
    const std::string message =
        ErrorOf([&] { kind.driver.execute(kind.driver.resolve(config), dir.path()); });
    EXPECT_EQ(message.rfind("config key 'demos.expert_policy' = '" + bad + "': ", 0), 0u)
        << message;
  }
}

}  // namespace experiment_kind_test
}  // namespace rkhs::experiments
