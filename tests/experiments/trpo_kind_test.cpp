// The trpo experiment kind end to end: a tiny CartPole run writes the ppo kind's columns and
// TRPO's, every accepted step within the trust region, a policy.bin that loads as PPO-clip's
// actor; a bad trainer value is refused naming its config key.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "experiments/kind_run.hpp"
#include "testing/errors.hpp"
#include "testing/metrics_csv.hpp"
#include "testing/temp_dir.hpp"

#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/search/ppo_clip.hpp"

namespace rkhs::experiments {
namespace {

using testing::ErrorOf;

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
  EXPECT_EQ(summary.at("env_steps").get<int>(), 1536);
  EXPECT_EQ(summary.at("iterations").get<int>(), 3);
  EXPECT_EQ(summary.at("training_status").get<std::string>(), "completed");
  std::ifstream csv(dir.File("metrics.csv"));
  std::string header, row;
  std::getline(csv, header);
  rkhs::testing::ExpectPpoMetricsColumns(header);
  const std::vector<std::string> names = rkhs::testing::SplitCsvLine(header);
  const auto column = [&](const std::string& name) {
    return rkhs::testing::ColumnIndex(names, name, header);
  };
  const std::size_t kl = column("kl"), accepted = column("step_accepted");
  int rows = 0;
  while (std::getline(csv, row)) {
    ++rows;
    const std::vector<std::string> cells = rkhs::testing::SplitCsvLine(row);
    ASSERT_EQ(cells.size(), names.size());
    EXPECT_EQ(cells[1], std::to_string(512 * rows));
    EXPECT_LE(std::stod(cells[kl]), 0.005);
    EXPECT_TRUE(cells[accepted] == "0" || cells[accepted] == "1");
  }
  EXPECT_EQ(rows, 3);
  const search::MlpPolicy policy = search::MlpPolicy::Load(dir.File(kPolicyFileName));
  EXPECT_EQ(policy.num_actions(), 2);

  const toml::table bad = toml::parse(
      "[experiment]\nkind = \"trpo\"\nname = \"t\"\n[env]\nname = \"cartpole\"\n"
      "[trpo]\nvf_minibatches = 3\n");
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad); })
                .find("config key 'trpo.vf_minibatches' = 3: must divide"),
            std::string::npos)
      << ErrorOf([&] { kind.driver.resolve(bad); });
}

}  // namespace
}  // namespace rkhs::experiments
