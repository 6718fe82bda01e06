// One conformance suite run on every environment and backend (STYLE.md point 9): deterministic
// reset for a seed, finite in-bounds rollouts, independent clones, truncation distinct from
// termination, Gymnasium's rewards, clear errors on bad input, and a determinism hash.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <numbers>
#include <random>
#include <vector>

#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::envs {
namespace {

// ---- the environments under test -----------------------------------------------------------

struct CartPoleAnalytic {
  static constexpr const char* kName = "cartpole";
  static EnvOptions Options() { return {}; }
};
struct CartPoleSemiImplicit {
  static constexpr const char* kName = "cartpole";
  static EnvOptions Options() {
    EnvOptions o;
    o.integrator = "semi-implicit";
    return o;
  }
};
struct CartPoleBox2dBackend {
  static constexpr const char* kName = "cartpole";
  static EnvOptions Options() {
    EnvOptions o;
    o.backend = "box2d";
    return o;
  }
};
struct AcrobotAnalytic {
  static constexpr const char* kName = "acrobot";
  static EnvOptions Options() { return {}; }
};
struct AcrobotAnalyticSubsteps {
  static constexpr const char* kName = "acrobot";
  static EnvOptions Options() {
    EnvOptions o;
    o.substeps = 20;
    return o;
  }
};
struct AcrobotBox2dBackend {
  static constexpr const char* kName = "acrobot";
  static EnvOptions Options() {
    EnvOptions o;
    o.backend = "box2d";
    return o;
  }
};
struct Bandit {
  static constexpr const char* kName = "bandit";
  static EnvOptions Options() { return {}; }
};

bool IsCartPole(const rkhs::rl::Environment& env) { return env.spec().name == "cartpole"; }
bool IsAcrobot(const rkhs::rl::Environment& env) { return env.spec().name == "acrobot"; }
bool IsBandit(const rkhs::rl::Environment& env) { return env.spec().name == "bandit"; }

// A policy that keeps the episode alive: a PD balance controller for CartPole (push toward
// the side the pole falls to, with a weak pull of the cart back to the centre), zero torque for
// Acrobot (from a reset state near the bottom, energy conservation keeps the tip far below the
// goal height).
int SurvivingAction(const rkhs::rl::Environment& env, const Eigen::VectorXd& obs) {
  if (IsCartPole(env)) {
    const double u = 0.05 * obs(0) + 0.1 * obs(1) + 10.0 * obs(2) + 2.0 * obs(3);
    return u > 0.0 ? 1 : 0;
  }
  return 1;
}

// A policy that ends Acrobot episodes: torque along the elbow's velocity dtheta2 pumps energy
// in (it reaches the goal in about 90 steps with the analytic and 110 with the box2d backend).
int PumpingAction(const Eigen::VectorXd& obs) { return obs(5) > 0.0 ? 2 : 0; }

template <typename T>
class EnvConformance : public ::testing::Test {
 protected:
  std::unique_ptr<rkhs::rl::Environment> Make() const { return MakeEnvironment(T::kName, T::Options()); }
};

using AllEnvironments =
    ::testing::Types<CartPoleAnalytic, CartPoleSemiImplicit, CartPoleBox2dBackend, AcrobotAnalytic,
                     AcrobotAnalyticSubsteps, AcrobotBox2dBackend, Bandit>;
TYPED_TEST_SUITE(EnvConformance, AllEnvironments);

// A seeded random rollout: every observation and reward, flags folded in, resets on episode end.
struct Trace {
  std::vector<double> values;
  bool operator==(const Trace& other) const { return values == other.values; }
};

Trace RandomRollout(rkhs::rl::Environment& env, std::uint64_t seed, int steps) {
  Trace trace;
  std::mt19937_64 policy_rng = rkhs::base::MakeGenerator(seed, 99);
  Eigen::VectorXd obs = env.Reset(seed);
  trace.values.insert(trace.values.end(), obs.data(), obs.data() + obs.size());
  for (int t = 0; t < steps; ++t) {
    const rkhs::rl::StepResult r = env.Step(rkhs::base::UniformInt(policy_rng, env.spec().num_actions));
    trace.values.insert(trace.values.end(), r.obs.data(), r.obs.data() + r.obs.size());
    trace.values.push_back(r.reward);
    trace.values.push_back(r.terminated + 2.0 * r.truncated);
    if (r.terminated || r.truncated) {
      obs = env.Reset();
      trace.values.insert(trace.values.end(), obs.data(), obs.data() + obs.size());
    }
  }
  return trace;
}

TYPED_TEST(EnvConformance, ResetIsDeterministicForASeed) {
  auto a = this->Make();
  auto b = this->Make();
  const Eigen::VectorXd obs_a = a->Reset(7);
  const Eigen::VectorXd obs_b = b->Reset(7);
  EXPECT_EQ(obs_a, obs_b);
  EXPECT_EQ(a->state(), b->state());
  // Reset(seed) again on a used environment gives the same initial state.
  a->Step(0);
  EXPECT_EQ(a->Reset(7), obs_a);
  if (!IsBandit(*a)) {
    // Reset() continues the generator (a new state); another seed gives another state.
    EXPECT_NE(a->Reset(), obs_a);
    EXPECT_NE(b->Reset(8), obs_a);
  }
  // Whole seeded rollouts (initial states, dynamics, reward noise) repeat exactly.
  auto c = this->Make();
  auto d = this->Make();
  EXPECT_TRUE(RandomRollout(*c, 11, 1500) == RandomRollout(*d, 11, 1500));
}

TYPED_TEST(EnvConformance, RandomRolloutsStayFiniteAndInsideDeclaredBounds) {
  auto env = this->Make();
  const rkhs::rl::EnvSpec& spec = env->spec();
  ASSERT_EQ(spec.obs_low.size(), spec.obs_dim);
  ASSERT_EQ(spec.obs_high.size(), spec.obs_dim);
  std::mt19937_64 rng = rkhs::base::MakeGenerator(3, 1);
  auto check = [&](const Eigen::VectorXd& obs, int episode, int t) {
    ASSERT_EQ(obs.size(), spec.obs_dim);
    for (int i = 0; i < spec.obs_dim; ++i) {
      ASSERT_TRUE(std::isfinite(obs(i))) << "episode " << episode << " step " << t << " obs " << i;
      ASSERT_GE(obs(i), spec.obs_low(i)) << "episode " << episode << " step " << t << " obs " << i;
      ASSERT_LE(obs(i), spec.obs_high(i)) << "episode " << episode << " step " << t << " obs " << i;
    }
  };
  for (int episode = 0; episode < 20; ++episode) {
    check(env->Reset(100 + episode), episode, 0);
    for (int t = 1; t <= 600; ++t) {
      // Acrobot: alternate random and energy-pumping episodes so fast states are visited.
      const Eigen::VectorXd obs = env->Observation();
      const int action = IsAcrobot(*env) && episode % 2 == 1 ? PumpingAction(obs)
                                                             : rkhs::base::UniformInt(rng, spec.num_actions);
      const rkhs::rl::StepResult r = env->Step(action);
      check(r.obs, episode, t);
      ASSERT_TRUE(std::isfinite(r.reward));
      if (r.terminated || r.truncated) break;
    }
  }
}

TYPED_TEST(EnvConformance, ClonesEvolveIndependently) {
  auto env = this->Make();
  env->Reset(5);
  for (int t = 0; t < 3; ++t) {
    if (env->Step(t % env->spec().num_actions).terminated) env->Reset();  // the bandit
  }
  auto clone = env->Clone();
  const Eigen::VectorXd state_before = env->state();
  const Eigen::VectorXd obs_before = env->Observation();
  // Stepping the clone leaves the original untouched.
  const rkhs::rl::StepResult clone_step = clone->Step(0);
  EXPECT_EQ(env->state(), state_before);
  EXPECT_EQ(env->Observation(), obs_before);
  // Under the same actions (and generator draws) the original and the clone agree exactly.
  auto twin = env->Clone();
  const rkhs::rl::StepResult env_step = env->Step(0);
  const rkhs::rl::StepResult twin_step = twin->Step(0);
  EXPECT_EQ(env_step.obs, twin_step.obs);
  EXPECT_EQ(env_step.reward, twin_step.reward);
  EXPECT_EQ(env_step.obs, clone_step.obs);
  EXPECT_EQ(env_step.reward, clone_step.reward);
  if (!IsBandit(*env)) {
    // Different actions from the same state give different next states.
    auto other = twin->Clone();
    const rkhs::rl::StepResult a = twin->Step(0);
    const rkhs::rl::StepResult b = other->Step(env->spec().num_actions - 1);
    EXPECT_NE(a.obs, b.obs);
  }
  // The clone carries the generator: its next reset matches the original's.
  auto copy = env->Clone();
  const Eigen::VectorXd copy_reset = copy->Reset();
  EXPECT_EQ(copy_reset, env->Reset());
}

TYPED_TEST(EnvConformance, TruncationAt500IsDistinctFromTermination) {
  auto env = this->Make();
  if (IsBandit(*env)) {
    // One-step episodes: terminated every step, never truncated, no time limit.
    EXPECT_EQ(env->spec().max_episode_steps, 0);
    for (int t = 0; t < 10; ++t) {
      env->Reset(static_cast<std::uint64_t>(t));
      const rkhs::rl::StepResult r = env->Step(t % env->spec().num_actions);
      EXPECT_TRUE(r.terminated);
      EXPECT_FALSE(r.truncated);
    }
    return;
  }
  EXPECT_EQ(env->spec().max_episode_steps, 500);
  for (int round = 0; round < 2; ++round) {  // the count restarts at every reset
    Eigen::VectorXd obs = env->Reset(21 + round);
    for (int t = 1; t <= 500; ++t) {
      const rkhs::rl::StepResult r = env->Step(SurvivingAction(*env, obs));
      ASSERT_FALSE(r.terminated) << "step " << t << ": the surviving policy failed";
      ASSERT_EQ(r.truncated, t == 500) << "step " << t;
      obs = r.obs;
    }
  }
  // A terminal step that is also the last allowed one carries both flags.
  auto raw = MakeEnvironment(TypeParam::kName, [] {
    EnvOptions o = TypeParam::Options();
    o.max_episode_steps = 0;
    return o;
  }());
  EXPECT_EQ(raw->spec().max_episode_steps, 0);
  rkhs::rl::TimeLimit one_step(std::move(raw), 1);
  Eigen::VectorXd near_terminal(4);
  if (IsCartPole(one_step)) {
    near_terminal << 2.399, 1.0, 0.0, 0.0;  // x passes 2.4 within one step
  } else {
    near_terminal << std::numbers::pi, 0.0, 0.0, 0.0;  // both links up: tip height 2 > 1
  }
  one_step.SetState(near_terminal);
  const rkhs::rl::StepResult r = one_step.Step(1);
  EXPECT_TRUE(r.terminated);
  EXPECT_TRUE(r.truncated);
}

TYPED_TEST(EnvConformance, RewardsFollowGymnasium) {
  auto env = this->Make();
  std::mt19937_64 rng = rkhs::base::MakeGenerator(17, 1);
  int terminal_episodes = 0;
  for (int episode = 0; episode < 10; ++episode) {
    Eigen::VectorXd obs = env->Reset(300 + episode);
    for (int t = 1; t <= 500; ++t) {
      const int action =
          IsAcrobot(*env) ? PumpingAction(obs) : rkhs::base::UniformInt(rng, env->spec().num_actions);
      const rkhs::rl::StepResult r = env->Step(action);
      if (IsCartPole(*env)) {
        ASSERT_EQ(r.reward, 1.0) << "step " << t << " (+1 also on the terminal step)";
      } else if (IsAcrobot(*env)) {
        ASSERT_EQ(r.reward, r.terminated ? 0.0 : -1.0) << "step " << t;
      } else {
        ASSERT_TRUE(r.reward == 0.0 || r.reward == 1.0);
      }
      obs = r.obs;
      if (r.terminated) ++terminal_episodes;
      if (r.terminated || r.truncated) break;
    }
  }
  // The random CartPole policy and the pumping Acrobot policy end every episode by termination
  // (so the terminal-step rewards above were exercised).
  EXPECT_EQ(terminal_episodes, 10);
}

TYPED_TEST(EnvConformance, BadInputGivesAClearError) {
  auto env = this->Make();
  const int n = env->spec().num_actions;
  // Before any reset.
  EXPECT_THROW(env->Step(0), Error);
  env->Reset(1);
  try {
    env->Step(n);
    FAIL() << "action out of range accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("action = " + std::to_string(n)), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(env->Step(-1), Error);
  try {
    env->SetState(Eigen::VectorXd::Zero(env->spec().state_dim + 1));
    FAIL() << "state of the wrong length accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("state has"), std::string::npos) << e.what();
  }
  if (env->spec().state_dim > 0) {
    Eigen::VectorXd bad = Eigen::VectorXd::Zero(env->spec().state_dim);
    bad(1) = std::nan("");
    EXPECT_THROW(env->SetState(bad), Error);
  }
  // After a terminal step.
  env->Reset(1);
  Eigen::VectorXd state(env->spec().state_dim);
  if (IsCartPole(*env)) state << 2.399, 1.0, 0.0, 0.0;
  if (IsAcrobot(*env)) state << std::numbers::pi, 0.0, 0.0, 0.0;
  env->SetState(state);
  ASSERT_TRUE(env->Step(1).terminated);
  EXPECT_THROW(env->Step(1), Error);
  // Unknown names and backends.
  EXPECT_THROW(MakeEnvironment("pendulum"), Error);
  EnvOptions bad_backend = TypeParam::Options();
  bad_backend.backend = "mujoco";
  EXPECT_THROW(MakeEnvironment(TypeParam::kName, bad_backend), Error);
}

// FNV-1a over the bytes of every number of a long seeded rollout.
std::uint64_t HashRollout(rkhs::rl::Environment& env, std::uint64_t seed, int steps) {
  const Trace trace = RandomRollout(env, seed, steps);
  std::uint64_t h = 1469598103934665603ULL;
  for (double v : trace.values) {
    unsigned char bytes[sizeof(double)];
    std::memcpy(bytes, &v, sizeof(double));
    for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ULL;
  }
  return h;
}

TYPED_TEST(EnvConformance, LongSeededRolloutHashIsReproducible) {
  auto a = this->Make();
  auto b = this->Make();
  const std::uint64_t ha = HashRollout(*a, 2024, 20000);
  const std::uint64_t hb = HashRollout(*b, 2024, 20000);
  EXPECT_EQ(ha, hb);
  // Another seed gives another stream.
  auto c = this->Make();
  EXPECT_NE(HashRollout(*c, 2025, 20000), ha);
  // A clone taken mid-way reproduces the rest of the original's trajectory.
  std::mt19937_64 rng = rkhs::base::MakeGenerator(8, 1);
  auto random_steps = [](rkhs::rl::Environment& env, std::mt19937_64& g, int steps) {
    std::uint64_t h = 1469598103934665603ULL;
    for (int t = 0; t < steps; ++t) {
      const rkhs::rl::StepResult r = env.Step(rkhs::base::UniformInt(g, env.spec().num_actions));
      for (Eigen::Index i = 0; i < r.obs.size(); ++i) {
        std::uint64_t bits;
        std::memcpy(&bits, &r.obs(i), sizeof(bits));
        h = (h ^ bits) * 1099511628211ULL;
      }
      if (r.terminated || r.truncated) env.Reset();
    }
    return h;
  };
  c->Reset(9);
  random_steps(*c, rng, 5000);
  auto d = c->Clone();
  std::mt19937_64 rng_d = rng;
  EXPECT_EQ(random_steps(*c, rng, 5000), random_steps(*d, rng_d, 5000));
}

// The bandit's stream is integer arithmetic and exact comparisons only (no libm, no
// contraction), so its hash is the same on every platform: a golden value.
TEST(EnvDeterminism, BanditRolloutMatchesGoldenHash) {
  auto env = MakeEnvironment("bandit");
  // Recorded from the first run of this test (x86-64, libstdc++); any platform must match.
  EXPECT_EQ(HashRollout(*env, 2024, 20000), 408207421916748515ULL);
}

// std::mt19937_64 is fully specified: the 10000th output of the default seed is fixed by the
// C++ standard ([rand.predef]); rkhs::base::SplitMix64 is a fixed bijection (value from its reference code).
TEST(EnvDeterminism, GeneratorsAreTheStandardOnes) {
  std::mt19937_64 g;
  g.discard(9999);
  EXPECT_EQ(g(), 9981545732273789042ULL);
  EXPECT_EQ(rkhs::base::SplitMix64(0), 0xE220A8397B1DCDAFULL);
}

}  // namespace
}  // namespace rkhs::envs
