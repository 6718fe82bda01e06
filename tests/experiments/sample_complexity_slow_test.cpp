// The sample-complexity experiment end to end on a small problem (label slow): on the 1-D chain
// with the Sobolev reward |x - c_a|^2.5 and the Matern-3/2 kernel, the closed form's L2 error at
// n = 2048 is below its error at n = 128 by at least the theory's factor 16^{-s/(2s+1)}, s being
// Q^pi's smoothness as the run reports it (summary `smoothness` = ChainProblem::QSmoothness() =
// 3, `theory_slope` = -3/7: factor 0.305; the kernel's order 2 would give the weaker 16^-0.4 =
// 0.330), within a margin of 1.5x (the constant in front of the rate is unknown and 5
// repetitions leave ~10% noise on a geometric mean): ratio <= 0.457.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "experiments/kind_run.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace sample_complexity_slow_test {

struct Measured {
  double l2 = 0.0;           // geometric mean of the closed form's L2 error over the repetitions
  double theory_slope = 0.0;  // summary theory_slope (the same in every repetition)
  double smoothness = 0.0;    // summary smoothness, the theory's s
};

Measured GeometricMeanL2(int n, int repetitions) {
  Measured m;
  const ExperimentKind& kind = FindExperimentKind("sample-complexity");
  double log_sum = 0.0;
  for (int seed = 0; seed < repetitions; ++seed) {
    toml::table config = kind_testing::KindConfig("sample-complexity", R"(
[chain]
reward = "sobolev"
reward_power = 2.5
gamma = 0.5
)" + std::string(kind_testing::kSobolevMatern32Tables));
    config.at_path("experiment").as_table()->insert("seed", seed);
    config.insert("sample", toml::table{{"n", n}});
    rkhs::testing::TempDir dir("sc_slow");
    const nlohmann::json s = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
    log_sum += std::log(s.at("estimators").at("closed_form").at("l2_error").get<double>());
    m.theory_slope = s.at("theory_slope").get<double>();
    m.smoothness = s.at("smoothness").get<double>();
  }
  m.l2 = std::exp(log_sum / repetitions);
  return m;
}

TEST(SampleComplexity, ErrorFallsAtLeastAtTheTheoryRateOnASmallSobolevProblem) {
  const Measured small = GeometricMeanL2(128, 5);
  const Measured large = GeometricMeanL2(2048, 5);
  // The rate asserted is Q^pi's (s = reward power + 1/2 = 3), not the kernel's order.
  EXPECT_DOUBLE_EQ(large.smoothness, 3.0);
  EXPECT_DOUBLE_EQ(large.theory_slope, -3.0 / 7.0);
  const double theory = std::pow(2048.0 / 128.0, large.theory_slope);
  std::printf("L2 error: n = 128 %.4g, n = 2048 %.4g, ratio %.3f (theory %.3f, s = %g)\n",
              small.l2, large.l2, large.l2 / small.l2, theory, large.smoothness);
  EXPECT_LE(large.l2 / small.l2, 1.5 * theory);
}

}  // namespace sample_complexity_slow_test
}  // namespace rkhs::experiments
