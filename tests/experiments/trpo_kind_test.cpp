// The trpo experiment kind end to end: a tiny CartPole run writes the ppo kind's columns and
// TRPO's, every accepted step within the trust region, a policy.bin that loads as PPO-clip's
// actor; a bad trainer value is refused naming its config key.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "experiments/kind_run.hpp"
#include "testing/metrics_csv.hpp"
#include "testing/temp_dir.hpp"

#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::experiments {
namespace trpo_kind_test {

TEST(TrpoKind, RunWritesTheTrpoColumnsAndAPolicyAndRefusesBadValues) {
  const ExperimentKind& kind = FindExperimentKind("trpo");
  const toml::table config = kind_testing::KindConfig("trpo", R"(
seed = 2
[env]
name = "cartpole"
[trpo]
num_steps = 128
vf_minibatches = 8
total_timesteps = 1536
max_kl = 0.005
)");
  rkhs::testing::TempDir dir("trpo_kind");
  const auto [resolved, summary] = kind_testing::ResolveAndExecute(kind, config, dir.path());
  EXPECT_EQ(resolved.at_path("trpo.gae_lambda").value_or(0.0), 0.97);
  kind_testing::ExpectCompleted(summary, 1536, 3);
  const rkhs::testing::MetricsCsv csv = rkhs::testing::ReadPpoMetricsCsv(dir.File("metrics.csv"));
  const std::size_t kl = csv.Column("kl"), accepted = csv.Column("step_accepted");
  ASSERT_EQ(csv.rows.size(), 3u);
  for (std::size_t k = 1; k <= csv.rows.size(); ++k) {
    const std::vector<std::string>& cells = csv.rows[k - 1];
    ASSERT_EQ(cells.size(), csv.names.size());
    EXPECT_EQ(cells[1], std::to_string(512 * k));
    EXPECT_LE(std::stod(cells[kl]), 0.005);
    EXPECT_TRUE(cells[accepted] == "0" || cells[accepted] == "1");
  }
  const search::MlpPolicy policy = search::MlpPolicy::Load(dir.File(kPolicyFileName));
  EXPECT_EQ(policy.num_actions(), 2);

  kind_testing::ExpectRefused(kind, "[env]\nname = \"cartpole\"\n[trpo]\nvf_minibatches = 3\n",
                              "config key 'trpo.vf_minibatches' = 3: must divide");
}

}  // namespace trpo_kind_test
}  // namespace rkhs::experiments
