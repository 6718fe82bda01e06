// The learning test of PPO-clip (label slow): CleanRL's defaults solve CartPole-v1 (Box2D
// backend, Gymnasium's semantics) for a fixed seed within 500,000 env steps — the target
// and the CleanRL figure.
#include <gtest/gtest.h>

#include <iostream>

#include "rkhs/search/ppo_clip.hpp"
#include "testing/box2d_cartpole.hpp"

namespace rkhs::search {
namespace ppo_clip_slow_test {

TEST(PpoClipLearning, SolvesCartPoleWithinHalfAMillionSteps) {
  const auto env = rkhs::testing::MakeBox2dCartPole();
  PpoClip::Options o;
  o.total_timesteps = 500000;
  o.seed = 1;
  rl::EarlyStopOnReturn<PpoClipIteration> stop(475.0, 5);
  PpoClip ppo(o);
  ppo.AddCallback(&stop);
  const PpoClip::Summary s = ppo.Train(*env);
  std::cout << s.BriefReport() << std::endl;
  ASSERT_TRUE(s.steps_to_threshold.has_value()) << s.BriefReport();
  EXPECT_LE(*s.steps_to_threshold, 500000) << s.BriefReport();
  EXPECT_GE(s.final_mean_return, 400.0) << s.BriefReport();
}

}  // namespace ppo_clip_slow_test
}  // namespace rkhs::search
