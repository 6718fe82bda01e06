// The itrpo experiment kind end to end: a tiny CartPole run writes the ppo kind's columns and
// iTRPO's, the replay buffer filling by one iteration's transitions at a time, a policy.bin that
// loads as PPO-clip's actor; a bad trainer value is refused naming its config key.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "experiments/kind_run.hpp"
#include "testing/metrics_csv.hpp"
#include "testing/temp_dir.hpp"

#include "rkhs/base/transitions.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::experiments {
namespace itrpo_kind_test {

TEST(ItrpoKind, RunWritesTheItrpoColumnsAndAPolicyAndRefusesBadValues) {
  const ExperimentKind& kind = FindExperimentKind("itrpo");
  const toml::table config = kind_testing::KindConfig("itrpo", R"(
seed = 2
[env]
name = "cartpole"
[itrpo]
num_steps = 64
total_timesteps = 768
learning_starts = 256
minibatch_size = 32
updates_per_iteration = 4
buffer_capacity = 512
tau = 0.5
)");
  rkhs::testing::TempDir dir("itrpo_kind");
  const auto [resolved, summary] = kind_testing::ResolveAndExecute(kind, config, dir.path());
  EXPECT_EQ(resolved.at_path("itrpo.alpha").value_or(0.0), 0.1);
  EXPECT_EQ(resolved.at_path("itrpo.tau").value_or(0.0), 0.5);
  kind_testing::ExpectCompleted(summary, 768, 3);
  const rkhs::testing::MetricsCsv csv = rkhs::testing::ReadPpoMetricsCsv(dir.File("metrics.csv"));
  const std::size_t buffer = csv.Column("buffer_size"), updates = csv.Column("updates");
  ASSERT_EQ(csv.rows.size(), 3u);
  for (std::size_t k = 1; k <= csv.rows.size(); ++k) {
    const std::vector<std::string>& cells = csv.rows[k - 1];
    ASSERT_EQ(cells.size(), csv.names.size());
    const int steps = 256 * static_cast<int>(k);
    EXPECT_EQ(cells[1], std::to_string(steps));
    // 4 environments x 64 steps per iteration into a buffer of 512.
    EXPECT_EQ(cells[buffer], std::to_string(std::min(512, steps)));
    // Updates start once learning_starts = 256 transitions are buffered: from iteration 1.
    EXPECT_EQ(cells[updates], "4");
  }
  const search::MlpPolicy policy = search::MlpPolicy::Load(dir.File(kPolicyFileName));
  EXPECT_EQ(policy.num_actions(), 2);

  kind_testing::ExpectRefused(kind, "[env]\nname = \"cartpole\"\n[itrpo]\nbuffer_capacity = 8\n",
                              "config key 'itrpo.buffer_capacity' = 8: must hold");
}

// Offline: a data set written by the program's own writer (base::WriteTransitionsCsv, the file
// `rkhs irl demos` writes) is the whole buffer, no env step is counted, metrics.csv's clock is
// gradient_steps, and summary.json carries the data set's size and pi_beta's fit and return.
TEST(ItrpoKind, AnOfflineRunTrainsOnTheDataSetAndReportsItsBehaviourFit) {
  rkhs::testing::TempDir dir("itrpo_kind_offline");
  base::Transitions t;
  const int n = 200;
  t.states = Eigen::MatrixXd::Random(n, 4) * 0.05;
  t.next_states = t.states + Eigen::MatrixXd::Random(n, 4) * 0.01;
  t.actions = Eigen::VectorXi::NullaryExpr(n, [](Eigen::Index i) { return int(i % 2); });
  t.rewards = Eigen::VectorXd::Ones(n);
  t.done = Eigen::VectorXd::Zero(n);
  t.done(n - 1) = 1.0;
  t.num_actions = 2;
  const std::string data = dir.File("data.csv");
  base::WriteTransitionsCsv(data, t);
  const ExperimentKind& kind = FindExperimentKind("itrpo");
  const toml::table config = kind_testing::KindConfig("itrpo", R"(
seed = 1
[env]
name = "cartpole"
[itrpo]
offline_dataset = ")" + data + R"("
offline_updates = 20
updates_per_iteration = 5
behaviour_fit_steps = 50
minibatch_size = 16
eval_every = 2
eval_episodes = 3
)");
  const auto [resolved, summary] = kind_testing::ResolveAndExecute(kind, config, dir.path());
  EXPECT_EQ(summary["env_steps"], 0);
  EXPECT_EQ(summary["gradient_steps"], 20);
  EXPECT_EQ(summary["offline_dataset_transitions"], n);
  // Alternating actions at near-identical states: the MLE is near 1/2 each, NLL near log 2.
  EXPECT_NEAR(summary["behaviour_nll"].get<double>(), std::log(2.0), 0.05);
  EXPECT_GT(summary["behaviour_eval_return"].get<double>(), 0.0);
  const rkhs::testing::MetricsCsv csv = rkhs::testing::ReadPpoMetricsCsv(dir.File("metrics.csv"));
  ASSERT_EQ(csv.rows.size(), 4u);
  const std::size_t clock = csv.Column("gradient_steps"), buffer = csv.Column("buffer_size");
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(csv.rows[k][1], "0");  // env_steps
    EXPECT_EQ(csv.rows[k][clock], std::to_string(5 * (k + 1)));
    EXPECT_EQ(csv.rows[k][buffer], std::to_string(n));
  }
}

}  // namespace itrpo_kind_test
}  // namespace rkhs::experiments
