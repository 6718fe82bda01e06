// A learning test (label slow): REPS with a Gaussian search distribution over the 5 weights of a
// linear CartPole policy improves the return of its mean policy (rkhs/search/episodic_search.hpp).
#include <gtest/gtest.h>

#include "rkhs/envs/registry.hpp"
#include "rkhs/search/episodic_search.hpp"

namespace rkhs::search {
namespace reps_cartpole_slow_test {

TEST(RepsCartPole, ImprovesTheLinearPolicy) {
  const auto env = envs::MakeEnvironment("cartpole", envs::EnvOptions{});
  // Five seeds (samples and episodes), each a separate run from mu_0 = 0, Sigma_0 = I.
  // Measured (stream ids 12, 13): final R(mu) 330.8, 221.4 and 185.8 on seeds 0, 3, 4 and >= 475
  // on seeds 1, 2 after 25 iterations; REPS's refit shrinks the covariance faster than its KL
  // bound allows (README), so not every seed reaches 475 in 25 iterations. The test asks what
  // "improves" means with margin: every seed gains >= 100 over the zero policy (< 20), and the
  // mean over seeds is >= 250 (measured >= 337).
  double total = 0.0;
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
    // The zero policy always pushes left (~9 steps).
    EXPECT_LT(initial, 20.0) << seed;
    EXPECT_GE(s.final_objective, initial + 100.0) << "seed " << seed << ": " << s.message;
    total += s.final_objective;
  }
  EXPECT_GE(total / 5.0, 250.0);
}

}  // namespace reps_cartpole_slow_test
}  // namespace rkhs::search
