// Learning test (label slow): continuous IRL with the functional update on CartPole (Box2D)
// improves the true return well beyond the random policy's, from 10 expert episodes.
#include <gtest/gtest.h>

#include <cstdio>

#include "rkhs/irl/continuous_irl.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "testing/box2d_cartpole.hpp"

namespace rkhs::irl {
namespace continuous_irl_slow_test {

TEST(ContinuousIrlSlow, FunctionalUpdateImprovesCartPoleOverRandom) {
  const auto env = rkhs::testing::MakeBox2dCartPole();
  // The expert: RKHS-PPO on the true reward (README's setting: 0.3 k^-0.5, 1000 samples).
  policy::RkhsPpo::Options po;
  po.max_iterations = 30;
  po.eval_every = 0;
  policy::RkhsPpo expert(po);
  ASSERT_TRUE(expert.Train(*env).usable());
  const Demonstrations demos = RecordEpisodes(expert.policy(), *env, 10, 1);
  ASSERT_GT(demos.MeanReturn(), 400.0);  // measured 499.7 (seed 0 expert)

  // IRL: 20 iterations of 2 PPO iterations on the learned reward, seed 1.
  policy::RkhsPpo::Options io = po;
  io.seed = 1;
  io.max_iterations = 40;
  io.eval_every = 0;
  ContinuousIrlOptions ci;
  ci.discriminator.landmarks = 200;
  ci.discriminator.l2_min = 1e-7;
  ci.discriminator.l2_points = 5;
  ci.max_expert_samples = 2000;
  policy::RkhsPpo learner(io);
  ContinuousIrl irl(ci, demos.data, kernels::KernelParams{}, io.krr.gamma, io.seed);
  irl.Attach(learner);
  const policy::Summary s = learner.Train(*env);
  ASSERT_TRUE(s.usable()) << s.message;
  const double random = policy::RkhsPpo::Evaluate(
      policy::SoftmaxPolicy(env->spec().num_actions, env->spec().obs_dim), *env, 20, 0, false);
  // Random: ~21; the irl_cartpole sweep's functional runs end at 412-500 (README), this one at
  // 431.7. A margin of
  // +150 over random (a return of ~170) is met by every seed measured and fails for a learner
  // that stays random or learns to terminate.
  EXPECT_GT(s.final_mean_return, random + 150.0)
      << "final " << s.final_mean_return << ", random " << random;
  std::printf("expert %.1f, random %.1f, IRL final %.1f\n", demos.MeanReturn(), random,
              s.final_mean_return);
  ASSERT_FALSE(irl.iterations().empty());
  EXPECT_EQ(irl.iterations().size(), 20u);
}

}  // namespace continuous_irl_slow_test
}  // namespace rkhs::irl
