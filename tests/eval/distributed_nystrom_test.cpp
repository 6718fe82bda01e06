// FixedPointKrr::FitDistributed on R ranks simulated in one process (base::InProcessGroup: one
// thread per rank, the same collectives MPI runs), each rank reading its own byte range of the
// CSV (base::ReadTransitionsCsvShard), against Fit on the whole file in one process.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <mutex>
#include <random>
#include <regex>
#include <string>
#include <vector>

#include "make_kernel.hpp"
#include "rkhs/base/comm.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/eval/fixed_point_krr.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::eval {
namespace distributed_nystrom_test {

// n transitions of a 2-d state and 3 actions, with both next-action columns (na and pi): more
// than one feature chunk (1024 rows) per action, so chunks straddle the ranks' ranges.
base::Transitions MakeData(Eigen::Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_int_distribution<int> act(0, 2);
  base::Transitions t;
  t.Resize(n, 2, 3);
  t.next_actions.resize(n);
  t.next_action_probs.resize(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) {
    t.states.row(i) << 2.0 * g(rng) + 1.0, 0.5 * g(rng);
    t.actions[i] = act(rng);
    t.next_states.row(i) = 0.9 * t.states.row(i) + 0.1 * Eigen::RowVector2d(g(rng), g(rng));
    t.rewards[i] = std::sin(t.states(i, 0)) + 0.1 * t.actions[i];
    t.done[i] = (i % 97 == 0) ? 1.0 : 0.0;
    t.next_actions[i] = act(rng);
    t.next_action_probs.row(i) << 0.2, 0.3, 0.5;
  }
  return t;
}

struct Fitted {
  Eigen::VectorXd beta, q_hat;  // coefficients on the landmarks; Q_hat on every row, file order
  Eigen::MatrixXd centers;
  SolveReport report;
};

Fitted FitOneProcess(const std::string& path, const FixedPointKrr::Options& o) {
  const base::Transitions data = base::ReadTransitionsCsv(path);
  FixedPointKrr krr(o);
  Fitted f;
  f.report = krr.Fit(data, MakeKernel(kernels::KernelType::kGaussian, 0.8, data.num_actions));
  f.beta = krr.expansion().coefficients;
  f.centers = krr.expansion().centers;
  f.q_hat = krr.Predict(data.states, data.actions);
  return f;
}

// Rank 0's result of the fit on R simulated ranks; Q_hat gathered from every rank's rows.
Fitted FitRanks(const std::string& path, const FixedPointKrr::Options& o, int ranks) {
  base::InProcessGroup group(ranks);
  Fitted f;
  std::mutex mu;
  group.Run([&](const base::Comm& comm) {
    const base::TransitionsShard shard = base::ReadTransitionsCsvShard(path, comm);
    FixedPointKrr krr(o);
    const SolveReport rep = krr.FitDistributed(
        shard.data, MakeKernel(kernels::KernelType::kGaussian, 0.8, shard.data.num_actions), comm);
    const Eigen::VectorXd q = krr.Predict(shard.data.states, shard.data.actions);
    const std::vector<double> all = comm.Gatherv(std::vector<double>(q.data(), q.data() + q.size()), 0);
    if (comm.rank() == 0) {
      std::lock_guard<std::mutex> lock(mu);
      f.report = rep;
      f.beta = krr.expansion().coefficients;
      f.centers = krr.expansion().centers;
      f.q_hat = Eigen::Map<const Eigen::VectorXd>(all.data(), static_cast<Eigen::Index>(all.size()));
    }
  });
  return f;
}

double RelativeDifference(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return (a - b).lpNorm<Eigen::Infinity>() / b.lpNorm<Eigen::Infinity>();
}

// A message without its timings ("setup 0.0052 s").
std::string WithoutTimes(const std::string& message) {
  return std::regex_replace(message, std::regex("setup [0-9.e+-]+ s"), "setup <t> s");
}

struct Case {
  const char* label;
  LandmarkSelection selection;
  NextActionForm form;
  bool standardize;
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.label; }

class DistributedNystrom : public ::testing::TestWithParam<Case> {};

// The landmarks are the single-process fit's (bit for bit: the same centres), and beta and Q_hat
// agree to 1e-10 relative. Tolerance: the ranks' sums of Psi^T D add the same products in another
// order (each rank's chunks, then the ranks), which moves each entry of the m x m system by a few
// ulps of the sum of its terms' magnitudes (~1e-15 relative); the solve amplifies that by at most
// the condition number of the whitened system (condition estimates 8e2-2e3 here), so the
// coefficients agree to ~1e-13 (measured: at most 1.5e-13), and 1e-10 leaves a wide margin. A
// second fit on the same rank count is the first bit for bit.
TEST_P(DistributedNystrom, EqualsTheSingleProcessFitOnEveryRankCount) {
  const Case c = GetParam();
  testing::TempDir dir("distributed_nystrom");
  const std::string path = dir.File("data.csv");
  base::WriteTransitionsCsv(path, MakeData(3500, 7), "a comment line\nand another");
  FixedPointKrr::Options o;
  o.solver = SolverType::kNystrom;
  o.landmarks = 60;
  o.lambda = 1e-4;
  o.gamma = 0.9;
  o.seed = 11;
  o.landmark_selection = c.selection;
  o.next_action = c.form;
  o.standardize = c.standardize;
  const Fitted one = FitOneProcess(path, o);
  ASSERT_TRUE(one.report.converged) << one.report.message;
  for (const int ranks : {1, 2, 3, 5}) {
    SCOPED_TRACE(std::string(c.label) + ", ranks = " + std::to_string(ranks));
    const Fitted many = FitRanks(path, o, ranks);
    ASSERT_TRUE(many.report.converged) << many.report.message;
    ASSERT_EQ(many.centers.rows(), one.centers.rows());
    EXPECT_TRUE(many.centers == one.centers) << "different landmarks";
    EXPECT_EQ(many.report.landmarks, one.report.landmarks);
    EXPECT_LT(RelativeDifference(many.beta, one.beta), 1e-10);
    ASSERT_EQ(many.q_hat.size(), one.q_hat.size());
    EXPECT_LT(RelativeDifference(many.q_hat, one.q_hat), 1e-10);
    // The same rank count twice: the same sums in the same order, the same numbers bit for bit.
    const Fitted again = FitRanks(path, o, ranks);
    EXPECT_TRUE(again.beta == many.beta) << "a second fit on " << ranks << " ranks differs";
    EXPECT_TRUE(again.q_hat == many.q_hat);
    std::printf("%s, %d ranks: beta and q_hat within %.2g and %.2g relative (condition %.3g)\n",
                c.label, ranks, RelativeDifference(many.beta, one.beta),
                RelativeDifference(many.q_hat, one.q_hat), one.report.condition_estimate);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Selections, DistributedNystrom,
    ::testing::Values(
        Case{"uniform_expected", LandmarkSelection::kUniform, NextActionForm::kExpected, false},
        Case{"kmeans_sampled", LandmarkSelection::kKMeansPlusPlus, NextActionForm::kSampled,
             false},
        Case{"kmeans_expected_standardized", LandmarkSelection::kKMeansPlusPlus,
             NextActionForm::kExpected, true},
        Case{"uniform_sampled_standardized", LandmarkSelection::kUniform,
             NextActionForm::kSampled, true}),
    [](const ::testing::TestParamInfo<Case>& p) { return std::string(p.param.label); });

// Matrix-free GMRES and BiCGSTAB (with the Nystrom preconditioner): the ranks share each product's
// kernel rows and run the same iteration on the same numbers, so the fit is the one-process fit
// bit for bit.
TEST(DistributedNystrom, MatrixFreeSolversEqualTheSingleProcessFitBitForBit) {
  testing::TempDir dir("distributed_nystrom");
  const std::string path = dir.File("data.csv");
  base::WriteTransitionsCsv(path, MakeData(500, 5));
  for (const SolverType solver : {SolverType::kGmres, SolverType::kBicgstab}) {
    FixedPointKrr::Options o;
    o.solver = solver;
    o.matrix_free = true;
    o.lambda = 1e-3;
    o.gamma = 0.9;
    o.landmarks = 40;
    o.preconditioner = Preconditioner::kNystrom;
    const Fitted one = FitOneProcess(path, o);
    ASSERT_TRUE(one.report.converged) << one.report.message;
    for (const int ranks : {2, 3}) {
      SCOPED_TRACE(std::string(base::EnumName(solver)) + ", ranks = " + std::to_string(ranks));
      const Fitted many = FitRanks(path, o, ranks);
      EXPECT_EQ(many.report.iterations, one.report.iterations);
      EXPECT_EQ(WithoutTimes(many.report.message), WithoutTimes(one.report.message));
      EXPECT_TRUE(many.beta == one.beta) << RelativeDifference(many.beta, one.beta);
      EXPECT_TRUE(many.q_hat == one.q_hat) << RelativeDifference(many.q_hat, one.q_hat);
    }
  }
}

// A bad line in rank 1's range fails every rank with the same error: rank 1's, naming the
// rank, the file and the line the single-process reader names.
TEST(DistributedNystrom, ABadLineInOneRanksRangeFailsEveryRankWithThatRanksError) {
  testing::TempDir dir("distributed_nystrom");
  const std::string path = dir.File("data.csv");
  base::WriteTransitionsCsv(path, MakeData(200, 3));
  {
    // Line 170 of 201 (the header is line 1) lies in the second of two halves.
    std::ifstream in(path);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::size_t at = 0;
    for (int line = 1; line < 170; ++line) at = text.find('\n', at) + 1;
    text.replace(at, text.find(',', at) - at, "oops");
    std::ofstream(path) << text;
  }
  std::string single;
  try {
    base::ReadTransitionsCsv(path);
  } catch (const Error& e) {
    single = e.what();
  }
  ASSERT_NE(single.find(":170: column 's0'"), std::string::npos) << single;
  base::InProcessGroup group(2);
  std::vector<std::string> messages(2);
  group.Run([&](const base::Comm& comm) {
    try {
      const base::TransitionsShard shard = base::ReadTransitionsCsvShard(path, comm);
    } catch (const base::CollectiveError& e) {
      messages[static_cast<std::size_t>(comm.rank())] = e.what();
    }
  });
  EXPECT_EQ(messages[0], "rank 1: " + single);
  EXPECT_EQ(messages[1], "rank 1: " + single);
}

// Dense gmres (matrix_free = false) is not distributed: refused, naming what is.
TEST(DistributedNystrom, RefusesSolversThatAreNotDistributedByName) {
  base::SerialComm comm;
  FixedPointKrr::Options o;
  o.solver = SolverType::kGmres;
  FixedPointKrr krr(o);
  const base::Transitions data = MakeData(50, 1);
  try {
    krr.FitDistributed(data, MakeKernel(kernels::KernelType::kGaussian, 1.0, 3), comm);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("solver = gmres: a distributed fit (several ranks) "
                                         "supports solver = nystrom, or matrix_free = true"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace distributed_nystrom_test
}  // namespace rkhs::eval
