// The chain-mirror-descent kind (open problems (b), (c)), via its driver: the records follow their
// definitions (Delta_k, the seed rule's n_k from the recorded ||f_k||_H, ||f_k||_H carried to the
// next iteration), and iteration 1 is rebuilt independently: the uniform policy's Q^pi by the
// reference solver, Q_hat_1 refitted from the same stream, the sup and L2 errors and the value
// gap recomputed.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "experiments/kind_run.hpp"
#include "testing/errors.hpp"
#include "testing/metrics_csv.hpp"
#include "testing/temp_dir.hpp"

#include "rkhs/base/random.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "rkhs/experiments/chain_mirror_descent_experiment.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/policy/step_schedule.hpp"
#include "rkhs/reference/chain.hpp"

namespace rkhs::experiments {
namespace chain_mirror_descent_test {

using testing::ErrorOf;

std::vector<std::map<std::string, double>> ReadCsv(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  const std::vector<std::string> names = rkhs::testing::SplitCsvLine(line);
  std::vector<std::map<std::string, double>> rows;
  while (std::getline(in, line)) {
    const std::vector<std::string> cells = rkhs::testing::SplitCsvLine(line);
    std::map<std::string, double> row;
    for (size_t i = 0; i < cells.size() && i < names.size(); ++i)
      row[names[i]] = cells[i] == "nan" ? NAN : std::stod(cells[i]);
    rows.push_back(row);
  }
  return rows;
}

TEST(ChainMirrorDescent, RecordsFollowTheirDefinitionsAndIterationOneIsRebuiltIndependently) {
  const ExperimentKind& kind = FindExperimentKind("chain-mirror-descent");
  const toml::table config = kind_testing::KindConfig("chain-mirror-descent", R"(
seed = 4
[reference]
nodes = 201
[training]
iterations = 4
[samples]
rule = "seed-gaussian"
initial = 100
max_samples = 400
constant = 1e-4
[measure]
grid_points = 301
norm_points = 51
)");
  rkhs::testing::TempDir dir("chain_md");
  const nlohmann::json summary = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
  const auto rows = ReadCsv(dir.File("metrics.csv"));
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(summary.at("iterations").get<int>(), 4);

  policy::SampleSchedule::Options so;
  so.rule = policy::SampleRule::kSeedGaussian;
  so.initial = 100;
  so.max_samples = 400;
  so.constant = 1e-4;
  const policy::SampleSchedule sizes(so);
  for (size_t i = 0; i < rows.size(); ++i) {
    const auto& r = rows[i];
    const int k = static_cast<int>(i) + 1;
    EXPECT_DOUBLE_EQ(r.at("step_size"), 1.0 / std::sqrt(k));
    policy::SampleContext sc;
    sc.policy_rkhs_norm = r.at("policy_rkhs_norm_start");
    sc.gamma = 0.9;
    sc.dim = 1;
    EXPECT_EQ(r.at("samples"), sizes.Size(k, sc)) << "iteration " << k;
    if (i > 0) {
      EXPECT_EQ(r.at("policy_rkhs_norm_start"), rows[i - 1].at("policy_rkhs_norm"));
    }
    EXPECT_TRUE(r.at("q_solver_converged") == 1.0);
    // The sup over every action bounds the pi_k-weighted and the optimal-action sups.
    EXPECT_GE(r.at("q_linf_error"), r.at("q_linf_error_pi_k"));
    EXPECT_GE(r.at("q_linf_error"), r.at("q_linf_error_greedy"));
    EXPECT_GE(r.at("q_linf_error"), r.at("q_l2_error"));
    EXPECT_GT(r.at("value_gap"), 0.0);
    // The 26 half-grid states are a subset of the 51: the interpolant's norm can only grow
    // (up to the ridge's effect, relative 1e-6).
    EXPECT_LE(r.at("q_true_rkhs_norm_lb_half"), r.at("q_true_rkhs_norm_lb") * (1 + 1e-6));
    EXPECT_LT(r.at("reference_discretization_error"), 1e-3);
  }
  EXPECT_EQ(rows[0].at("policy_rkhs_norm_start"), 0.0);
  EXPECT_EQ(rows[0].at("samples"), 100);  // from the uniform policy (N = 0): n_1 = initial
  EXPECT_GT(rows[3].at("samples"), 100);  // the rule grew with ||f_k||_H and k

  // Iteration 1 rebuilt: pi_1 uniform.
  reference::ChainOptions co;
  co.nodes = 201;
  const reference::ChainProblem problem(co);
  const reference::ChainPolicy uniform = [](const Eigen::Ref<const Eigen::MatrixXd>& s) {
    return Eigen::MatrixXd::Constant(s.rows(), 3, 1.0 / 3.0);
  };
  std::mt19937_64 rng =
      base::MakeGenerator(base::StreamSeed(4, base::Stream::kChainMirrorDescent, 1));
  const base::Transitions data = problem.SampleUnder(100, rng, uniform);
  eval::FixedPointKrr::Options ko;
  ko.lambda = 1e-4 * std::log(100.0) / 10.0;  // seed-gaussian: c n^-1/2 log n
  ko.gamma = 0.9;
  kernels::KernelParams kp;
  kp.bandwidth = 0.1;
  eval::FixedPointKrr fit(ko);
  ASSERT_TRUE(fit.Fit(data, kernels::StateActionKernel(kernels::Kernel(kp), 3)).converged);
  const reference::ChainPolicyEvaluator ev(problem, 201);
  const Eigen::MatrixXd grid = Eigen::VectorXd::LinSpaced(301, 0.0, 1.0);
  const Eigen::MatrixXd q_true = ev.Q(ev.Evaluate(uniform), grid);
  const Eigen::MatrixXd diff = q_true - fit.PredictAllActions(grid);
  // Same data, same solver: the fits agree to round-off; the errors to 1e-9 relative.
  EXPECT_NEAR(rows[0].at("q_linf_error"), diff.cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(rows[0].at("q_l2_error"), std::sqrt(diff.array().square().rowwise().mean().mean()),
              1e-9);
  const Eigen::MatrixXd q_star = ev.Q(ev.Optimal(), grid);
  EXPECT_NEAR(rows[0].at("value_gap"),
              (q_star.rowwise().maxCoeff() - q_true.rowwise().mean()).mean(), 1e-9);
  EXPECT_NEAR(rows[0].at("lambda"), ko.lambda, 1e-18);

  // Bad input names the key.
  toml::table bad = config;
  bad.insert_or_assign("chain", toml::table{{"dim", 2}});
  EXPECT_NE(ErrorOf([&] { kind.driver.resolve(bad); }).find("chain.dim"), std::string::npos);
}

}  // namespace chain_mirror_descent_test
}  // namespace rkhs::experiments
