// rkhs/testing/env_conformance.hpp — the environment conformance suite (as
// OpenSpiel's basic_tests): what every rl::Environment must do, checked through the interface
// only, without branches on the environment. A test program passes factories:
//
//   #include "testing/env_conformance.hpp"     // in exactly one source file of the program
//   using rkhs::testing::EnvConformance;
//   INSTANTIATE_TEST_SUITE_P(Registry, EnvConformance, ::testing::ValuesIn(cases),
//                            rkhs::testing::EnvCaseName);
//
// The checks (each also callable on its own, rkhs::testing::conformance::*):
//   * Reset(seed) is deterministic: two instances agree, a used instance repeats it, and whole
//     seeded random rollouts repeat exactly;
//   * random rollouts give observations of spec().obs_dim finite numbers inside the declared
//     bounds, Observation() agrees with the step's observation, rewards are finite, and
//     `truncated` comes exactly at spec().max_episode_steps (never for a raw environment);
//   * clones are independent deep copies (stepping one leaves the other untouched; both evolve
//     identically; the generator is copied) and SetState(state()) reproduces the trajectory;
//   * truncation is distinct from termination: a TimeLimit(k) wrapper sets `truncated` at step k
//     and leaves `terminated`, rewards and observations exactly those of the unwrapped twin;
//   * Step before the first Reset, Step after a terminal step (reached by StepToATerminalState), an
//   action outside
//     [0, num_actions), an observation buffer of the wrong size and a malformed state are refused
//     with rkhs::Error, and a refused call leaves the environment unchanged;
//   * a long seeded rollout hashes the same twice, another seed gives another hash, and a clone
//     taken mid-way reproduces the rest.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <memory>
#include <ostream>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::testing {

/// One environment under test.
struct EnvCase {
  /// Test-name suffix: letters, digits and underscores only (e.g. "cartpole_box2d").
  std::string label;
  /// Builds a fresh, never-reset instance (as the registry's MakeEnvironment does).
  std::function<std::unique_ptr<rl::Environment>()> make;
};
inline void PrintTo(const EnvCase& c, std::ostream* os) { *os << c.label; }
/// The name generator for INSTANTIATE_TEST_SUITE_P.
inline std::string EnvCaseName(const ::testing::TestParamInfo<EnvCase>& info) {
  return info.param.label;
}

namespace conformance {

/// Every observation, reward and flag of a seeded random rollout of `steps` steps (a new
/// episode with Reset() after each end).
inline std::vector<double> RandomRollout(rl::Environment& env, std::uint64_t seed, int steps) {
  std::vector<double> values;
  std::mt19937_64 policy = base::MakeGenerator(seed, 99);
  Eigen::VectorXd obs = env.Reset(seed);
  values.insert(values.end(), obs.data(), obs.data() + obs.size());
  for (int t = 0; t < steps; ++t) {
    const rl::StepResult r = env.Step(base::UniformInt(policy, env.spec().num_actions));
    values.insert(values.end(), r.obs.data(), r.obs.data() + r.obs.size());
    values.push_back(r.reward);
    values.push_back(r.terminated + 2.0 * r.truncated);
    if (r.terminated || r.truncated) {
      obs = env.Reset();
      values.insert(values.end(), obs.data(), obs.data() + obs.size());
    }
  }
  return values;
}

/// FNV-1a over the bytes of every number of RandomRollout(env, seed, steps).
inline std::uint64_t HashRollout(rl::Environment& env, std::uint64_t seed, int steps) {
  std::uint64_t h = 1469598103934665603ULL;
  for (double v : RandomRollout(env, seed, steps)) {
    unsigned char bytes[sizeof(double)];
    std::memcpy(bytes, &v, sizeof(double));
    for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ULL;
  }
  return h;
}

inline void ResetIsDeterministicForASeed(const EnvCase& c) {
  auto a = c.make();
  auto b = c.make();
  const Eigen::VectorXd obs_a = a->Reset(7);
  EXPECT_EQ(obs_a, b->Reset(7));
  EXPECT_EQ(a->state(), b->state());
  // Reset(seed) again on a used environment gives the same initial state.
  a->Step(0);
  EXPECT_EQ(a->Reset(7), obs_a);
  EXPECT_EQ(a->state(), b->state());
  // Whole seeded rollouts (initial states, dynamics, reward noise) repeat exactly.
  auto x = c.make();
  auto y = c.make();
  EXPECT_TRUE(RandomRollout(*x, 11, 1500) == RandomRollout(*y, 11, 1500));
}

inline void RandomRolloutsStayFiniteAndInsideDeclaredBounds(const EnvCase& c) {
  auto env = c.make();
  const rl::EnvSpec& spec = env->spec();
  ASSERT_GT(spec.obs_dim, 0);
  ASSERT_GT(spec.num_actions, 0);
  ASSERT_EQ(spec.obs_low.size(), spec.obs_dim);
  ASSERT_EQ(spec.obs_high.size(), spec.obs_dim);
  ASSERT_EQ(static_cast<int>(spec.state_names.size()), spec.state_dim);
  const int limit = spec.max_episode_steps;
  std::mt19937_64 rng = base::MakeGenerator(3, 1);
  auto check = [&](const Eigen::VectorXd& obs, int episode, int t) {
    ASSERT_EQ(obs.size(), spec.obs_dim);
    for (int i = 0; i < spec.obs_dim; ++i) {
      ASSERT_TRUE(std::isfinite(obs(i))) << "episode " << episode << " step " << t << " obs " << i;
      ASSERT_GE(obs(i), spec.obs_low(i)) << "episode " << episode << " step " << t << " obs " << i;
      ASSERT_LE(obs(i), spec.obs_high(i)) << "episode " << episode << " step " << t << " obs " << i;
    }
    ASSERT_EQ(env->Observation(), obs) << "episode " << episode << " step " << t;
    const Eigen::VectorXd state = env->state();
    ASSERT_EQ(state.size(), spec.state_dim);
    ASSERT_TRUE(state.allFinite()) << "episode " << episode << " step " << t;
  };
  for (int episode = 0; episode < 20; ++episode) {
    check(env->Reset(100 + episode), episode, 0);
    for (int t = 1; t <= 600; ++t) {
      const rl::StepResult r = env->Step(base::UniformInt(rng, spec.num_actions));
      check(r.obs, episode, t);
      ASSERT_TRUE(std::isfinite(r.reward)) << "episode " << episode << " step " << t;
      ASSERT_EQ(r.truncated, limit > 0 && t >= limit) << "episode " << episode << " step " << t;
      if (r.terminated || r.truncated) break;
    }
  }
}

inline void ClonesEvolveIndependently(const EnvCase& c) {
  auto env = c.make();
  std::mt19937_64 rng = base::MakeGenerator(5, 1);
  env->Reset(5);
  for (int t = 0; t < 3; ++t) {
    const rl::StepResult r = env->Step(base::UniformInt(rng, env->spec().num_actions));
    if (r.terminated || r.truncated) env->Reset();
  }
  auto clone = env->Clone();
  const Eigen::VectorXd state_before = env->state();
  const Eigen::VectorXd obs_before = env->Observation();
  EXPECT_EQ(clone->state(), state_before);
  EXPECT_EQ(clone->Observation(), obs_before);
  // Stepping the clone leaves the original untouched.
  const rl::StepResult clone_step = clone->Step(0);
  EXPECT_EQ(env->state(), state_before);
  EXPECT_EQ(env->Observation(), obs_before);
  // Under the same actions (and generator draws) the original and its clones agree exactly.
  auto twin = env->Clone();
  const rl::StepResult env_step = env->Step(0);
  const rl::StepResult twin_step = twin->Step(0);
  EXPECT_EQ(env_step.obs, twin_step.obs);
  EXPECT_EQ(env_step.reward, twin_step.reward);
  EXPECT_EQ(env_step.terminated, twin_step.terminated);
  EXPECT_EQ(env_step.obs, clone_step.obs);
  EXPECT_EQ(env_step.reward, clone_step.reward);
  // The clone carries the generator: its next reset matches the original's.
  auto copy = env->Clone();
  EXPECT_EQ(copy->Reset(), env->Reset());
  EXPECT_EQ(copy->state(), env->state());
}

inline void SetStateReproducesTheTrajectory(const EnvCase& c) {
  auto a = c.make();
  std::mt19937_64 rng = base::MakeGenerator(4, 1);
  a->Reset(4);
  for (int t = 0; t < 2; ++t) {
    const rl::StepResult r = a->Step(base::UniformInt(rng, a->spec().num_actions));
    if (r.terminated || r.truncated) a->Reset();
  }
  const Eigen::VectorXd state = a->state();
  auto b = c.make();
  b->Reset(99);
  b->SetState(state);
  EXPECT_EQ(b->state(), state);
  EXPECT_EQ(b->Observation(), a->Observation());
  // The observation of the next step is a function of the state and the action (reward noise
  // comes from each instance's own generator, so rewards may differ).
  const int action = base::UniformInt(rng, a->spec().num_actions);
  EXPECT_EQ(a->Step(action).obs, b->Step(action).obs);
}

inline void TruncationIsDistinctFromTermination(const EnvCase& c) {
  for (int k = 1; k <= 3; ++k) {
    for (std::uint64_t seed = 0; seed < 5; ++seed) {
      rl::TimeLimit wrapped(c.make(), k);
      auto twin = c.make();
      const int twin_limit = twin->spec().max_episode_steps;
      EXPECT_EQ(wrapped.spec().max_episode_steps, k);
      EXPECT_EQ(wrapped.Reset(seed), twin->Reset(seed));
      std::mt19937_64 rng = base::MakeGenerator(seed, 7);
      for (int t = 1; t <= k + 1; ++t) {
        const int action = base::UniformInt(rng, twin->spec().num_actions);
        const rl::StepResult w = wrapped.Step(action);
        const rl::StepResult r = twin->Step(action);
        EXPECT_EQ(w.obs, r.obs) << "k " << k << " step " << t;
        EXPECT_EQ(w.reward, r.reward) << "k " << k << " step " << t;
        EXPECT_EQ(w.terminated, r.terminated) << "k " << k << " step " << t;
        // Truncated from step k on (Gymnasium lets stepping go on and keeps the flag).
        EXPECT_EQ(w.truncated, t >= k) << "k " << k << " step " << t;
        EXPECT_EQ(r.truncated, twin_limit > 0 && t >= twin_limit) << "k " << k << " step " << t;
        if (r.terminated) break;
      }
    }
  }
}

inline void StepBeforeResetIsRefused(const EnvCase& c) {
  auto env = c.make();
  EXPECT_THROW(env->Step(0), Error);
  Eigen::VectorXd obs(env->spec().obs_dim);
  EXPECT_THROW(env->StepInto(0, obs), Error);
  // After a Reset the same call succeeds.
  env->Reset(1);
  EXPECT_NO_THROW(env->Step(0));
}

/// Steps `env` to a terminal state without knowing anything about it: random actions from a
/// reset, stepping on through truncations; failing that, random actions from reset states scaled
/// by growing factors (1 to 1000) through SetState (states SetState refuses are skipped). Returns
/// false if no terminal step was found.
inline bool StepToATerminalState(rl::Environment& env, std::uint64_t seed) {
  std::mt19937_64 rng = base::MakeGenerator(seed, 1);
  const int n = env.spec().num_actions;
  env.Reset(seed);
  for (int t = 0; t < 20000; ++t) {
    if (env.Step(base::UniformInt(rng, n)).terminated) return true;
  }
  for (int attempt = 0; attempt < 400; ++attempt) {
    const double scale = std::pow(10.0, 3.0 * (attempt % 40) / 39.0);
    env.Reset();
    try {
      env.SetState(env.state() * scale);
    } catch (const Error&) {
      continue;
    }
    for (int t = 0; t < 50; ++t) {
      if (env.Step(base::UniformInt(rng, n)).terminated) return true;
    }
  }
  return false;
}

inline void StepAfterATerminalStepIsRefused(const EnvCase& c) {
  auto env = c.make();
  ASSERT_TRUE(StepToATerminalState(*env, 6)) << "no terminal state found";
  const Eigen::VectorXd state = env->state();
  EXPECT_THROW(env->Step(0), Error);
  EXPECT_EQ(env->state(), state);
  env->Reset(6);
  EXPECT_NO_THROW(env->Step(0));
}

inline void BadInputIsRefusedAndLeavesTheEnvironmentUnchanged(const EnvCase& c) {
  auto env = c.make();
  const rl::EnvSpec& spec = env->spec();
  const int n = spec.num_actions;
  env->Reset(1);
  const Eigen::VectorXd state = env->state();
  try {
    env->Step(n);
    ADD_FAILURE() << "action " << n << " accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("action = " + std::to_string(n)), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(env->Step(-1), Error);
  Eigen::VectorXd wrong(spec.obs_dim + 1);
  EXPECT_THROW(env->StepInto(0, wrong), Error);
  EXPECT_EQ(env->state(), state);
  try {
    env->SetState(Eigen::VectorXd::Zero(spec.state_dim + 1));
    ADD_FAILURE() << "state of the wrong length accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("state has"), std::string::npos) << e.what();
  }
  if (spec.state_dim > 0) {
    Eigen::VectorXd bad = state;
    bad(spec.state_dim - 1) = std::nan("");
    EXPECT_THROW(env->SetState(bad), Error);
  }
  EXPECT_EQ(env->state(), state);
  // The refused calls did not disturb the episode: it steps as an untouched twin does.
  auto twin = c.make();
  twin->Reset(1);
  EXPECT_EQ(env->Step(0).obs, twin->Step(0).obs);
}

inline void LongSeededRolloutHashIsReproducible(const EnvCase& c) {
  auto a = c.make();
  auto b = c.make();
  const std::uint64_t ha = HashRollout(*a, 2024, 20000);
  EXPECT_EQ(HashRollout(*b, 2024, 20000), ha);
  // Another seed gives another stream.
  auto x = c.make();
  EXPECT_NE(HashRollout(*x, 2025, 20000), ha);
  // A clone taken mid-way reproduces the rest of the original's trajectory.
  auto random_steps = [](rl::Environment& env, std::mt19937_64& g, int steps) {
    std::uint64_t h = 1469598103934665603ULL;
    for (int t = 0; t < steps; ++t) {
      const rl::StepResult r = env.Step(base::UniformInt(g, env.spec().num_actions));
      for (Eigen::Index i = 0; i < r.obs.size(); ++i) {
        std::uint64_t bits;
        std::memcpy(&bits, &r.obs(i), sizeof(bits));
        h = (h ^ bits) * 1099511628211ULL;
      }
      if (r.terminated || r.truncated) env.Reset();
    }
    return h;
  };
  std::mt19937_64 rng = base::MakeGenerator(8, 1);
  x->Reset(9);
  random_steps(*x, rng, 5000);
  auto y = x->Clone();
  std::mt19937_64 rng_y = rng;
  EXPECT_EQ(random_steps(*x, rng, 5000), random_steps(*y, rng_y, 5000));
}

}  // namespace conformance

/// The parameterised suite over EnvCase factories (instantiate it once per test program).
class EnvConformance : public ::testing::TestWithParam<EnvCase> {};

TEST_P(EnvConformance, ResetIsDeterministicForASeed) {
  conformance::ResetIsDeterministicForASeed(GetParam());
}
TEST_P(EnvConformance, RandomRolloutsStayFiniteAndInsideDeclaredBounds) {
  conformance::RandomRolloutsStayFiniteAndInsideDeclaredBounds(GetParam());
}
TEST_P(EnvConformance, ClonesEvolveIndependently) {
  conformance::ClonesEvolveIndependently(GetParam());
}
TEST_P(EnvConformance, SetStateReproducesTheTrajectory) {
  conformance::SetStateReproducesTheTrajectory(GetParam());
}
TEST_P(EnvConformance, TruncationIsDistinctFromTermination) {
  conformance::TruncationIsDistinctFromTermination(GetParam());
}
TEST_P(EnvConformance, StepBeforeResetIsRefused) {
  conformance::StepBeforeResetIsRefused(GetParam());
}
TEST_P(EnvConformance, StepAfterATerminalStepIsRefused) {
  conformance::StepAfterATerminalStepIsRefused(GetParam());
}
TEST_P(EnvConformance, BadInputIsRefusedAndLeavesTheEnvironmentUnchanged) {
  conformance::BadInputIsRefusedAndLeavesTheEnvironmentUnchanged(GetParam());
}
TEST_P(EnvConformance, LongSeededRolloutHashIsReproducible) {
  conformance::LongSeededRolloutHashIsReproducible(GetParam());
}

}  // namespace rkhs::testing
