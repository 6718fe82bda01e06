// The RKHS-PPO experiment kind of the runner: config errors name the key, resolved configs
// round-trip, and a run's metrics do not depend on the thread count.
#include <gtest/gtest.h>
#include <omp.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "rkhs/base/error.hpp"
#include "rkhs/experiments/ppo_experiment.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "testing/metrics_csv.hpp"

namespace rkhs::experiments {
namespace ppo_experiment_test {
namespace fs = std::filesystem;

toml::table Tiny() {
  return toml::parse(R"(
[experiment]
name = "tiny"
seed = 3
[env]
name = "cartpole"
backend = "analytic"
[samples]
initial = 300
[training]
max_iterations = 4
[eval]
every = 2
episodes = 2
)");
}

std::string ErrorOf(const std::string& text) {
  try {
    PpoExperimentDriver().resolve(toml::parse(text));
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(PpoExperiment, BadConfigsFailWithAClearMessage) {
  const std::string head = "[experiment]\nname = \"x\"\n[env]\nname = \"cartpole\"\n";
  EXPECT_NE(ErrorOf(head + "[schedule]\npowr = 0.5\n").find("'schedule.powr': unknown"),
            std::string::npos);
  EXPECT_NE(ErrorOf(head + "[schedule]\nc = -1.0\n").find("schedule.c"), std::string::npos)
      << ErrorOf(head + "[schedule]\nc = -1.0\n");
  const std::string bad_env = ErrorOf("[experiment]\nname = \"x\"\n[env]\nname = \"pendulum\"\n");
  EXPECT_NE(bad_env.find("pendulum"), std::string::npos) << bad_env;
  EXPECT_NE(ErrorOf(head + "[env.extra]\nfoo = 1\n").find("env.extra.foo"), std::string::npos);
  EXPECT_NE(ErrorOf("[env]\nname = \"cartpole\"\n").find("experiment"), std::string::npos);
  EXPECT_NE(ErrorOf(head + "[krr]\ngamma = 1.5\n").find("gamma"), std::string::npos);
  EXPECT_NE(ErrorOf(head + "[kernel]\ntype = \"rbf\"\n").find("rbf"), std::string::npos);
  EXPECT_EQ(ErrorOf(head), "");
  // A value of the wrong TOML type is refused, naming the key and the expected type.
  EXPECT_EQ(ErrorOf(head + "[training]\nmax_iterations = \"4\"\n"),
            "config key 'training.max_iterations' = '4': expected an integer");
  EXPECT_EQ(ErrorOf(head + "[krr]\nsolver = 3\n"),
            "config key 'krr.solver' = 3: expected a string");
  EXPECT_EQ(ErrorOf(head + "[eval]\ngreedy = 1\n"),
            "config key 'eval.greedy' = 1: expected true or false");
  EXPECT_EQ(ErrorOf(head + "[schedule]\nc = 1\n"), "");  // an integer is a number
  EXPECT_EQ(ErrorOf(head + "[kernel]\nbandwidths = [1, 2.5, 1, 1]\n"), "");
  // The experiment name is one folder under --results.
  for (const char* name : {"..", ".", "a/b", ""})
    EXPECT_NE(
        ErrorOf("[experiment]\nname = \"" + std::string(name) + "\"\n[env]\nname = \"cartpole\"\n")
            .find("must be one folder name"),
        std::string::npos)
        << name;
}

TEST(PpoExperiment, ResolvedConfigIsAFixedPoint) {
  const auto driver = PpoExperimentDriver();
  const toml::table once = driver.resolve(Tiny());
  const toml::table reread = toml::parse(FormatToml(once));
  EXPECT_EQ(FormatToml(driver.resolve(reread)), FormatToml(once));
  EXPECT_EQ(*once["experiment"]["seed"].value<std::int64_t>(), 3);
  EXPECT_EQ(*once["samples"]["initial"].value<std::int64_t>(), 300);
}

// metrics.csv without the columns that measure time.
std::vector<std::string> MetricsWithoutTimings(const fs::path& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> header = rkhs::testing::SplitCsvLine(line);
  const auto timing = policy::TimingColumns();
  std::vector<std::string> rows;
  while (std::getline(in, line)) {
    const std::vector<std::string> cells = rkhs::testing::SplitCsvLine(line);
    std::string kept;
    for (std::size_t k = 0; k < cells.size(); ++k)
      if (std::find(timing.begin(), timing.end(), header.at(k)) == timing.end())
        kept += cells[k] + ",";
    rows.push_back(kept);
  }
  return rows;
}

TEST(PpoExperiment, TheSameSeedGivesIdenticalMetricsWithOneAndTwoThreads) {
  const auto driver = PpoExperimentDriver();
  const toml::table cfg = driver.resolve(Tiny());
  const fs::path dir = fs::temp_directory_path() / ("rkhs_ppo_threads_" + std::to_string(getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "one");
  fs::create_directories(dir / "two");
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const auto s1 = driver.execute(cfg, dir / "one");
  omp_set_num_threads(2);
  const auto s2 = driver.execute(cfg, dir / "two");
  omp_set_num_threads(saved);
  const auto m1 = MetricsWithoutTimings(dir / "one" / "metrics.csv");
  const auto m2 = MetricsWithoutTimings(dir / "two" / "metrics.csv");
  ASSERT_EQ(m1.size(), 4u);
  EXPECT_EQ(m1, m2);  // bit-identical text: 17 significant digits of every value
  EXPECT_EQ(s1["final_mean_return"], s2["final_mean_return"]);
  EXPECT_EQ(s1["env_steps"], 1200);
  fs::remove_all(dir);
}

// Nothing leaks from one run into the next in one process (the `kl` column
// differed in its last digits depending on which runs came before): seed 3 alone, and seed 3
// after a run of another seed and another schedule, write the same metrics.csv.
TEST(PpoExperiment, ARunDoesNotDependOnTheRunsBeforeItInTheProcess) {
  const auto driver = PpoExperimentDriver();
  const toml::table cfg = driver.resolve(Tiny());
  toml::table other_config = Tiny();
  other_config["experiment"].as_table()->insert_or_assign("seed", 11);
  other_config.insert_or_assign("schedule", toml::table{{"power", 1.5}, {"c", 0.7}});
  const toml::table other = driver.resolve(other_config);
  const fs::path dir = fs::temp_directory_path() / ("rkhs_ppo_order_" + std::to_string(getpid()));
  fs::remove_all(dir);
  for (const char* d : {"alone", "other", "after"}) fs::create_directories(dir / d);
  driver.execute(cfg, dir / "alone");
  driver.execute(other, dir / "other");
  driver.execute(cfg, dir / "after");
  const auto alone = MetricsWithoutTimings(dir / "alone" / "metrics.csv");
  ASSERT_EQ(alone.size(), 4u);
  EXPECT_EQ(alone, MetricsWithoutTimings(dir / "after" / "metrics.csv"));
  EXPECT_NE(alone, MetricsWithoutTimings(dir / "other" / "metrics.csv"));  // not a constant
  fs::remove_all(dir);
}

}  // namespace ppo_experiment_test
}  // namespace rkhs::experiments
