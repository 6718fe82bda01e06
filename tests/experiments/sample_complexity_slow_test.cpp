// The sample-complexity experiment end to end on a small problem (label slow): on the 1-D chain
// with the Sobolev reward |x - c_a|^2.5 and the Matern-3/2 kernel (the kernel's order 2 gives the
// slope -2/5 = -0.4; the theory's s is Q's smoothness, 3 on this chain, whose slope -3/7 = -0.429
// is steeper, so the kernel-order factor is the weaker check), the closed form's L2 error at
// n = 2048 is below its error at n = 128 by at least 16^-0.4 = 0.33, within a margin of 1.5x (the
// constant in front of the rate is unknown and 5 repetitions leave ~10% noise on a geometric
// mean): ratio <= 0.50.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "experiments/kind_run.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::experiments {
namespace sample_complexity_slow_test {

double GeometricMeanL2(int n, int repetitions) {
  const ExperimentKind& kind = FindExperimentKind("sample-complexity");
  double log_sum = 0.0;
  for (int seed = 0; seed < repetitions; ++seed) {
    toml::table config = kind_testing::KindConfig("sample-complexity", R"(
[chain]
reward = "sobolev"
reward_power = 2.5
gamma = 0.5
[kernel]
type = "matern32"
bandwidth = 0.2
[rate]
regime = "sobolev"
lambda_scale = 1e-4
[kgd]
enabled = false
)");
    config.at_path("experiment").as_table()->insert("seed", seed);
    config.insert("sample", toml::table{{"n", n}});
    rkhs::testing::TempDir dir("sc_slow");
    const nlohmann::json s = kind_testing::ResolveAndExecute(kind, config, dir.path()).summary;
    log_sum += std::log(s.at("estimators").at("closed_form").at("l2_error").get<double>());
  }
  return std::exp(log_sum / repetitions);
}

TEST(SampleComplexity, ErrorFallsAtLeastAtTheTheoryRateOnASmallSobolevProblem) {
  const double small = GeometricMeanL2(128, 5);
  const double large = GeometricMeanL2(2048, 5);
  const double theory = std::pow(2048.0 / 128.0, -0.4);
  std::printf("L2 error: n = 128 %.4g, n = 2048 %.4g, ratio %.3f (theory %.3f)\n", small, large,
              large / small, theory);
  EXPECT_LE(large / small, 1.5 * theory);
}

}  // namespace sample_complexity_slow_test
}  // namespace rkhs::experiments
