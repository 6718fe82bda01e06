// The reps, more, improvement-bounds and implicit-trust-vi kinds (search_experiment.hpp): a small
// run of each through its driver, the summary against the library's own guarantees (the MORE
// quadratic reached, no bound above the true improvement, Theorem 1 to 1e-10), config errors
// naming their key.
#include <gtest/gtest.h>
#include <toml++/toml.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "experiments/kind_run.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "testing/errors.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace search_experiment_test {

using testing::ErrorOf;

nlohmann::json RunKind(const std::string& kind_name, const std::string& text, const char* tag) {
  const ExperimentKind& kind = FindExperimentKind(kind_name);
  rkhs::testing::TempDir dir(tag);
  nlohmann::json s =
      kind_testing::ResolveAndExecute(kind, kind_testing::KindConfig(kind_name, text), dir.path())
          .summary;
  std::ifstream csv(dir.File("metrics.csv"));
  int rows = -1;
  for (std::string line; std::getline(csv, line);) ++rows;
  s["csv_rows"] = rows;
  return s;
}

TEST(SearchKinds, MoreReachesTheQuadratic) {
  // As gaussian_search_test's ReachesTheQuadraticOptimum for more (6 iterations there).
  const nlohmann::json s = RunKind("more", R"(
[objective]
name = "quadratic"
dim = 10
[search]
samples_per_iteration = 40
reuse_iterations = 2
entropy_loss = 0.5
max_iterations = 15
)",
                                   "more_kind");
  ASSERT_TRUE(s.at("iterations_to_target").is_number()) << s.dump();
  EXPECT_LE(s.at("final_distance").get<double>(), 1e-3);
  EXPECT_EQ(s.at("csv_rows").get<int>(), s.at("iterations").get<int>());
}

TEST(SearchKinds, RepsOnCartPoleReadsTheEnvTable) {
  const nlohmann::json s = RunKind("reps", R"(
[objective]
name = "env"
[env]
name = "cartpole"
[search]
samples_per_iteration = 10
max_iterations = 2
)",
                                   "reps_kind");
  EXPECT_EQ(s.at("env").get<std::string>(), "cartpole");
  EXPECT_EQ(s.at("dim").get<int>(), 5);
  EXPECT_GT(s.at("env_steps").get<long>(), 0);
}

// The Garnet MDP of the tabular kinds' runs: 8 states, 3 actions.
constexpr const char* kSmallMdp = R"(
[mdp]
states = 8
actions = 3
)";

TEST(SearchKinds, ImprovementBoundsHoldOnEveryPair) {
  const nlohmann::json s = RunKind("improvement-bounds", std::string(kSmallMdp) + R"(
[pairs]
count = 40
)",
                                   "bounds_kind");
  EXPECT_EQ(s.at("bound_violations").get<int>(), 0);
  EXPECT_EQ(s.at("cpi_guarantee_violations").get<int>(), 0);
  EXPECT_GT(s.at("cpi_steps").get<int>(), 0);  // the odd pairs move along the advantage
  EXPECT_LE(s.at("max_pdl_error").get<double>(), 1e-10);
  EXPECT_EQ(s.at("csv_rows").get<int>(), 40);
}

TEST(SearchKinds, ImplicitTrustViTheorem1AndCorollary2) {
  const nlohmann::json s = RunKind("implicit-trust-vi", std::string(kSmallMdp) + R"(
[vi]
tau = 0.3
iterations = 200
[data]
transitions = 500
)",
                                   "vi_kind");
  EXPECT_LE(s.at("max_policy_gap").get<double>(), 1e-10);
  // 200 iterations contract at max(gamma, tau) = 0.9: 0.9^200 ~ 7e-10 of the initial gap.
  EXPECT_LE(s.at("final_limit_gap").get<double>(), 1e-8);
  EXPECT_EQ(s.at("csv_rows").get<int>(), 200);
}

TEST(SearchKinds, ConfigErrorsNameTheKey) {
  const ExperimentKind& reps = FindExperimentKind("reps");
  EXPECT_NE(ErrorOf([&] {
              reps.driver.resolve(toml::parse(
                  "[experiment]\nkind = \"reps\"\nname = \"x\"\n[search]\nepsilon = -1.0\n"));
            }).find("search.epsilon"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              reps.driver.resolve(
                  toml::parse("[experiment]\nkind = \"reps\"\nname = \"x\"\n"
                              "[env]\nname = \"cartpole\"\n"));
            }).find("objective.name"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] {
              FindExperimentKind("implicit-trust-vi")
                  .driver.resolve(toml::parse("[experiment]\nkind = \"implicit-trust-vi\"\n"
                                              "name = \"x\"\n[vi]\ntau = 1.0\n"));
            }).find("vi.tau"),
            std::string::npos);
}

}  // namespace search_experiment_test
}  // namespace rkhs::experiments
