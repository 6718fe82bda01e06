// The learning test of TRPO (label slow): its defaults (Spinning Up's step, a 4 x 512 batch)
// solve CartPole-v1 (Box2D backend, Gymnasium's semantics) for a fixed seed well within the
// 300,000 steps of experiments/configs/baseline_cartpole_trpo.toml, where 3 seeds reached the
// 100-episode criterion at 28,672 steps (docs/results/trpo_cartpole.md).
#include <gtest/gtest.h>

#include <iostream>

#include "rkhs/search/trpo.hpp"
#include "testing/box2d_cartpole.hpp"

namespace rkhs::search {
namespace trpo_slow_test {

TEST(TrpoLearning, SolvesCartPoleWithinOneHundredThousandSteps) {
  const auto env = rkhs::testing::MakeBox2dCartPole();
  Trpo::Options o;
  o.total_timesteps = 100352;  // 49 iterations of 2048
  o.seed = 1;
  o.eval_every = 7;            // every 14,336 steps, 100 episodes: Gymnasium's criterion
  o.eval_episodes = 100;
  Trpo trpo(o);
  const Trpo::Summary s = trpo.Train(*env);
  std::cout << s.BriefReport() << std::endl;
  EXPECT_EQ(s.status, rl::TrainingStatus::kCompleted) << s.BriefReport();
  ASSERT_TRUE(s.steps_to_solved.has_value()) << s.BriefReport();
  EXPECT_LE(*s.steps_to_solved, 100352) << s.BriefReport();
  EXPECT_GE(s.final_eval_return, 475.0) << s.BriefReport();
  for (const TrpoIteration& r : s.iterations) EXPECT_LE(r.kl, o.step.max_kl);
}

}  // namespace trpo_slow_test
}  // namespace rkhs::search
