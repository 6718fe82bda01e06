// The moto experiment kind end to end: a tiny MOTO run and a tiny REPS run on Pendulum's
// swing-up write the trainers' columns plus their own, count the same episodes, report the
// reference controller's return on the evaluation episodes (computed here independently with
// envs::PendulumSwingUpController); a bad value is refused naming its config key.
#include <gtest/gtest.h>

#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "experiments/kind_run.hpp"
#include "testing/errors.hpp"
#include "testing/metrics_csv.hpp"
#include "testing/temp_dir.hpp"

#include "rkhs/base/random.hpp"
#include "rkhs/envs/pendulum.hpp"
#include "rkhs/experiments/experiment_kind.hpp"

namespace rkhs::experiments {
namespace moto_kind_test {

using testing::ErrorOf;

std::vector<std::string> Header(const std::string& path, int* rows) {
  std::ifstream csv(path);
  std::string header, row;
  std::getline(csv, header);
  *rows = 0;
  while (std::getline(csv, row)) ++*rows;
  return rkhs::testing::SplitCsvLine(header);
}

bool Has(const std::vector<std::string>& names, const std::string& name) {
  for (const auto& n : names)
    if (n == name) return true;
  return false;
}

TEST(MotoKind, MotoAndRepsRunsWriteTheirColumnsAndTheReferenceReturn) {
  const ExperimentKind& kind = FindExperimentKind("moto");
  const std::string rest = R"(
seed = 3
[env]
max_episode_steps = 30
[moto]
episodes_per_iteration = 5
max_iterations = 3
[search]
samples_per_iteration = 5
max_iterations = 3
[eval]
episodes = 4
)";
  rkhs::testing::TempDir dir("moto_kind");
  std::filesystem::create_directories(dir.path() / "moto");
  std::filesystem::create_directories(dir.path() / "reps");
  const auto moto = kind_testing::ResolveAndExecute(kind, kind_testing::KindConfig("moto", rest),
                                                    dir.path() / "moto");
  const auto reps = kind_testing::ResolveAndExecute(
      kind, kind_testing::KindConfig("moto", rest + "[method]\nname = \"reps\"\n"),
      dir.path() / "reps");
  EXPECT_EQ(moto.resolved.at_path("pendulum.initial").value_or(std::string()), "bottom");
  for (const auto* run : {&moto, &reps}) {
    EXPECT_EQ(run->summary.at("training_status").get<std::string>(), "completed");
    EXPECT_EQ(run->summary.at("episodes").get<int>(), 15);
    EXPECT_EQ(run->summary.at("env_steps").get<int>(), 15 * 30);
    EXPECT_EQ(run->summary.at("env_spec").at("action_high").at(0).get<double>(), 2.0);
  }
  EXPECT_EQ(moto.summary.at("method").get<std::string>(), "moto");
  EXPECT_EQ(moto.summary.at("horizon").get<int>(), 30);
  EXPECT_EQ(reps.summary.at("method").get<std::string>(), "reps");
  EXPECT_EQ(reps.summary.at("dim").get<int>(), 4);
  // The reference controller on the same evaluation episodes, computed here.
  envs::PendulumParameters p;
  p.initial = envs::PendulumInitial::kBottom;
  envs::Pendulum env(p);
  const envs::PendulumSwingUpController c(p);
  double total = 0.0;
  for (int j = 0; j < 4; ++j) {
    Eigen::VectorXd obs = env.Reset(base::StreamSeed(3, base::Stream::kEvalEpisodes, j));
    for (int t = 0; t < 30; ++t) {
      const rl::StepResult r = env.Step(Eigen::VectorXd::Constant(1, c.Act(obs)));
      total += r.reward;
      obs = r.obs;
    }
  }
  EXPECT_DOUBLE_EQ(moto.summary.at("reference_return").get<double>(), total / 4);
  EXPECT_DOUBLE_EQ(reps.summary.at("reference_return").get<double>(), total / 4);
  int rows = 0;
  const auto moto_cols = Header((dir.path() / "moto" / "metrics.csv").string(), &rows);
  EXPECT_EQ(rows, 3);
  for (const char* col : {"iteration", "env_steps", "mean_return", "eval_return", "kl", "episodes",
                          "max_kl", "entropy_loss", "eta", "omega", "model_r2"})
    EXPECT_TRUE(Has(moto_cols, col)) << col;
  const auto reps_cols = Header((dir.path() / "reps" / "metrics.csv").string(), &rows);
  EXPECT_EQ(rows, 3);
  for (const char* col : {"episodes", "eval_return", "dual_kl"}) EXPECT_TRUE(Has(reps_cols, col));

  const toml::table bad = kind_testing::KindConfig("moto", "[moto]\nepsilon = -1\n");
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad); }).find("moto.epsilon"), std::string::npos)
      << ErrorOf([&] { kind.driver.resolve(bad); });
  const toml::table bad_env = kind_testing::KindConfig("moto", "[pendulum]\ninitial = \"top\"\n");
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad_env); }).find("pendulum.initial"),
            std::string::npos);
}

}  // namespace moto_kind_test
}  // namespace rkhs::experiments
