// A solved CartPole landmark policy, saved, loaded and warm-started (RkhsPpo::Train(env,
// initial); docs/design.md "Warm-starting the landmark span"). The reference for "the same
// policy" is the trained run's own last 100-episode evaluation: RkhsPpo::Evaluate of the loaded
// file with the run's seed reproduces it exactly (the evaluation `rkhs eval --policy FILE --seed
// S --episodes 100` makes, tests/experiments/policy_files_test.cpp); the warm start's first
// evaluation (after one mirror step) must stay solved.
#include <gtest/gtest.h>

#include <string>

#include "rkhs/envs/registry.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs::policy {
namespace {

// experiments/configs/targets/cartpole_box2d.toml's settings on the analytic CartPole, with the
// replay cut to 5000 transitions and at most 600 atoms so that an iteration takes ~1 s.
RkhsPpo::Options SolvedCartPole() {
  RkhsPpo::Options o;
  o.seed = 0;
  o.max_iterations = 25;
  o.step.rule = StepRule::kKlTarget;
  o.step.kl_target = 0.05;
  o.step.kl_power = 1.0;
  o.samples.initial = 1000;
  o.replay_batches = 0;
  o.replay_max_transitions = 5000;
  o.kernel.type = kernels::KernelType::kGaussian;
  o.kernel.bandwidths = Eigen::Vector4d(0.5, 0.5, 0.05, 0.5);
  o.standardize = Standardization::kNone;
  o.behavior_epsilon = 0.1;
  o.policy.representation = Representation::kLandmark;
  o.landmarks.ald_threshold = 0.05;
  o.landmarks.max_size = 600;
  o.eval_every = 1;
  o.eval_episodes = 100;
  return o;
}

// Stops once an evaluation's mean is 500 (every episode ran to the time limit).
struct StopAt500 : IterationCallback {
  CallbackAction OnIteration(const IterationSummary& r) override {
    return r.eval_return >= 500.0 ? CallbackAction::kStop : CallbackAction::kContinue;
  }
};

TEST(LandmarkWarmStartSlow, ASolvedCartPolePolicyWarmStartsSolved) {
  const auto env = envs::MakeEnvironment("cartpole");
  const RkhsPpo::Options o = SolvedCartPole();
  RkhsPpo first(o);
  StopAt500 stop;
  first.AddCallback(&stop);
  const Summary s = first.Train(*env);
  ASSERT_TRUE(s.usable()) << s.message;
  const double trained = s.iterations.back().eval_return;
  ASSERT_EQ(trained, 500.0) << "not solved in " << s.iterations.size() << " iterations";
  testing::TempDir dir("warm_start_solved");
  first.policy().Save(dir.File("policy.bin"));
  const SoftmaxPolicy loaded = SoftmaxPolicy::Load(dir.File("policy.bin"));
  // The same policy: the run's own evaluation, bit for bit.
  EXPECT_EQ(RkhsPpo::Evaluate(loaded, *env, 100, o.seed, false), trained);
  RkhsPpo::Options w = o;
  w.max_iterations = 1;
  RkhsPpo warm(w);
  const Summary ws = warm.Train(*env, &loaded);
  ASSERT_TRUE(ws.usable()) << ws.message;
  ASSERT_EQ(ws.iterations.size(), 1u);
  // Solved (>= 475, CartPole-v1's threshold) after the warm start's first step (a KL-targeted
  // step of eps_1 = 0.05 nats on the batch's states).
  EXPECT_GE(ws.iterations[0].eval_return, 475.0);
  std::printf("trained to %.1f in %zu iterations (%lld atoms); warm start's first evaluation %.2f\n",
              trained, s.iterations.size(),
              static_cast<long long>(s.iterations.back().num_centers),
              ws.iterations[0].eval_return);
}

}  // namespace
}  // namespace rkhs::policy
