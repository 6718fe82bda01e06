// A learning test (label slow): REPS with a Gaussian search distribution over the 5 weights of a
// linear CartPole policy improves the return of its mean policy (rkhs/search/episodic_search.hpp).
#include <gtest/gtest.h>

#include "rkhs/envs/registry.hpp"
#include "rkhs/search/episodic_search.hpp"

namespace rkhs::search {
namespace {

TEST(RepsCartPole, ImprovesTheLinearPolicy) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  // Five seeds (samples and episodes), each a separate run from mu_0 = 0, Sigma_0 = I.
  for (std::uint64_t seed = 0; seed < 5; ++seed) {
    LinearPolicyReturn objective(*env, /*episodes=*/1, /*report_episodes=*/10, seed);
    EpisodicSearchOptions o;
    o.algorithm = SearchAlgorithm::kReps;
    o.samples_per_iteration = 30;
    o.epsilon = 1.0;
    o.max_iterations = 25;
    o.target_return = 475.0;  // Gymnasium's CartPole-v1 threshold
    o.seed = seed;
    const EpisodicSearchSummary s = RunEpisodicSearch(objective, o);
    ASSERT_FALSE(s.iterations.empty());
    const double initial = objective.Report(Eigen::VectorXd::Zero(objective.dim()));
    // The zero policy always pushes left (~9 steps). A linear policy can balance the pole for
    // the full 500 steps; README "REPS and MORE" measured 2-6 iterations on the sweep's seeds,
    // so 25 iterations (750 evaluations) is a wide margin.
    EXPECT_LT(initial, 20.0) << seed;
    EXPECT_GE(s.final_objective, 475.0) << "seed " << seed << ": " << s.message;
  }
}

}  // namespace
}  // namespace rkhs::search
