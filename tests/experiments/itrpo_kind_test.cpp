// The itrpo experiment kind end to end: a tiny CartPole run writes the ppo kind's columns and
// iTRPO's, the replay buffer filling by one iteration's transitions at a time, a policy.bin that
// loads as PPO-clip's actor; a bad trainer value is refused naming its config key.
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
  EXPECT_EQ(summary.at("env_steps").get<int>(), 768);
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
  const std::size_t buffer = column("buffer_size"), updates = column("updates");
  int rows = 0;
  while (std::getline(csv, row)) {
    ++rows;
    const std::vector<std::string> cells = rkhs::testing::SplitCsvLine(row);
    ASSERT_EQ(cells.size(), names.size());
    EXPECT_EQ(cells[1], std::to_string(256 * rows));
    // 4 environments x 64 steps per iteration into a buffer of 512.
    EXPECT_EQ(cells[buffer], std::to_string(std::min(512, 256 * rows)));
    // Updates start once learning_starts = 256 transitions are buffered: from iteration 1.
    EXPECT_EQ(cells[updates], "4");
  }
  EXPECT_EQ(rows, 3);
  const search::MlpPolicy policy = search::MlpPolicy::Load(dir.File(kPolicyFileName));
  EXPECT_EQ(policy.num_actions(), 2);

  const toml::table bad = toml::parse(
      "[experiment]\nkind = \"itrpo\"\nname = \"t\"\n[env]\nname = \"cartpole\"\n"
      "[itrpo]\nbuffer_capacity = 8\n");
  EXPECT_NE(ErrorOf([&] {
              kind.driver.resolve(bad);
            }).find("config key 'itrpo.buffer_capacity' = 8: must hold"),
            std::string::npos)
      << ErrorOf([&] { kind.driver.resolve(bad); });
}

}  // namespace
}  // namespace rkhs::experiments
