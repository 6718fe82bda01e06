// Statistical learning tests of RKHS-PPO (CTest label "slow"): does the prototype's setting solve
// CartPole and Acrobot (analytic backends) within the sample budgets?
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <vector>

#include "rkhs/rl/environment.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "policy/cartpole_target.hpp"

namespace rkhs::policy {
namespace rkhs_ppo_slow_test {

// The prototype's setting: Gaussian kernel on per-batch standardized states, lambda = 1e-4,
// n_k = 1000, Delta_k = 0.3 k^{-1/2}, expected next-action form, dense LU.
RkhsPpo::Options PrototypeOptions(std::uint64_t seed, int iterations) {
  RkhsPpo::Options o;
  o.seed = seed;
  o.max_iterations = iterations;
  o.eval_every = 0;
  return o;
}

TEST(RkhsPpoSlow, CartPoleReaches475WithinBudgetAndStaysSolved) {
  // Budget: 15 iterations of 1000 steps. The target is <= 8000 steps (median over seeds)
  // and staying solved; measured with these seeds: 5000, 6000, 8000 steps. Each seed must reach
  // 475 by 12000 steps and stay at or above it from some iteration to the end.
  const auto env = envs::MakeEnvironment("cartpole");
  std::vector<std::int64_t> steps;
  for (std::uint64_t seed : {1, 2, 3}) {
    RkhsPpo ppo(PrototypeOptions(seed, 15));
    const Summary s = ppo.Train(*env);
    std::printf("seed %llu: %s\n", static_cast<unsigned long long>(seed), s.BriefReport().c_str());
    ASSERT_TRUE(s.usable()) << s.message;
    ASSERT_TRUE(s.steps_to_threshold.has_value()) << "seed " << seed;
    EXPECT_LE(*s.steps_to_threshold, 12000) << "seed " << seed;
    EXPECT_TRUE(s.batch_stays_from_iteration.has_value()) << "seed " << seed;
    EXPECT_GE(s.final_mean_return, 475.0) << "seed " << seed;
    steps.push_back(*s.steps_to_threshold);
  }
  std::sort(steps.begin(), steps.end());
  EXPECT_LE(steps[1], 8000) << "median steps to 475";
}

TEST(RkhsPpoSlow, AcrobotWithTheStateValueBaselineReachesMinus100) {
  // experiments/configs/acrobot_target.toml on the analytic backend, 20 iterations: the
  // state-value baseline, bandwidth 1.5, Delta_k = 1.0 k^-1/2, n_k = 1000. Measured (10 seeds,
  // 60 iterations): 10/10 reach -100, median 8,000 steps, at most 15,000; seeds 0, 1, 2 at
  // 5,000, 10,000 and 7,000 (without the baseline 7,000, 16,000, 13,000). The budget is
  // 20,000 steps: every seed must reach -100 within it, and the median must be <= 10,000 (the
  // direct fit's median for these seeds, 13,000, fails this).
  const auto env = envs::MakeEnvironment("acrobot");
  std::vector<std::int64_t> steps;
  for (std::uint64_t seed : {0, 1, 2}) {
    RkhsPpo::Options o = PrototypeOptions(seed, 20);
    o.q_baseline = QBaseline::kStateValue;
    o.kernel.bandwidth = 1.5;
    o.step.scale = 1.0;
    RkhsPpo ppo(o);
    const Summary s = ppo.Train(*env);
    std::printf("seed %llu: %s\n", static_cast<unsigned long long>(seed), s.BriefReport().c_str());
    ASSERT_TRUE(s.usable()) << s.message;
    ASSERT_TRUE(s.steps_to_threshold.has_value()) << "seed " << seed;
    EXPECT_LE(*s.steps_to_threshold, 20000) << "seed " << seed;
    steps.push_back(*s.steps_to_threshold);
  }
  std::sort(steps.begin(), steps.end());
  EXPECT_LE(steps[1], 10000) << "median steps to -100";
}

}  // namespace rkhs_ppo_slow_test
}  // namespace rkhs::policy

namespace rkhs::policy {
namespace rkhs_ppo_slow_test {

TEST(RkhsPpoLandmarkSlow, BoxCartPoleIsSolvedUnderTheHundredEpisodeCriterion) {
  // experiments/configs/targets/cartpole_box2d.toml (the landmark span on raw states), 12
  // iterations, seeds 0-2, every iteration evaluated on 100 episodes. Measured on 10 seeds (300
  // iterations): every seed solved at 4,000-5,000 training steps. Each of these seeds must be
  // solved (Gymnasium's criterion: a 100-episode mean >= 475) by 8,000 steps.
  envs::EnvOptions eo;
  eo.backend = "box2d";
  const auto env = envs::MakeEnvironment("cartpole", eo);
  for (std::uint64_t seed : {0, 1, 2}) {
    RkhsPpo::Options o = testing::CartPoleTargetOptions();
    o.seed = seed;
    o.max_iterations = 12;
    RkhsPpo ppo(o);
    const Summary s = ppo.Train(*env);
    std::printf("seed %llu: %s\n", static_cast<unsigned long long>(seed), s.BriefReport().c_str());
    ASSERT_TRUE(s.usable()) << s.message;
    ASSERT_TRUE(s.steps_to_solved.has_value()) << "seed " << seed;
    EXPECT_LE(*s.steps_to_solved, 8000) << "seed " << seed;
    EXPECT_LE(s.iterations.back().num_centers, 1000);
  }
}

}  // namespace rkhs_ppo_slow_test
}  // namespace rkhs::policy
