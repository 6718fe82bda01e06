// The conformance suite (testing/env_conformance.hpp) over every environment and backend of the
// registry, and over the corridor fixture; what the registry says about each environment agrees
// with what it builds; determinism golden values.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/time_limit.hpp"
#include "testing/corridor.hpp"
#include "testing/env_conformance.hpp"

namespace rkhs::envs {
namespace conformance_test {

using testing::EnvCase;
using testing::EnvConformance;

// Every registered (environment, backend) with its default options, as MakeEnvironment builds it.
std::vector<EnvCase> RegistryCases() {
  std::vector<EnvCase> cases;
  for (const EnvironmentEntry& entry : Environments()) {
    for (const EnvBackend& backend : entry.backends) {
      EnvOptions options;
      options.backend = backend.name;
      cases.push_back({entry.name + "_" + backend.name,
                       [name = entry.name, options] { return MakeEnvironment(name, options); }});
    }
  }
  return cases;
}

INSTANTIATE_TEST_SUITE_P(Registry, EnvConformance, ::testing::ValuesIn(RegistryCases()),
                         testing::EnvCaseName);

INSTANTIATE_TEST_SUITE_P(
    Fixtures, EnvConformance,
    ::testing::Values(EnvCase{"corridor", [] { return std::make_unique<testing::Corridor>(); }},
                      EnvCase{"corridor_time_limit_3",
                              [] {
                                return std::make_unique<rl::TimeLimit>(
                                    std::make_unique<testing::Corridor>(), 3);
                              }}),
    testing::EnvCaseName);

TEST(EnvRegistry, ListsTheBuiltInEnvironmentsFirstWithTheirBackends) {
  // The built-in table first; environments registered by a program (this executable's toy
  // environment test) follow.
  const std::vector<std::string> names = EnvironmentNames();
  ASSERT_GE(names.size(), 3u);
  EXPECT_EQ(std::vector<std::string>(names.begin(), names.begin() + 3),
            (std::vector<std::string>{"cartpole", "acrobot", "bandit"}));
  EXPECT_EQ(EnvironmentBackends("cartpole"), (std::vector<std::string>{"analytic", "box2d"}));
  EXPECT_EQ(EnvironmentBackends("acrobot"), (std::vector<std::string>{"analytic", "box2d"}));
  EXPECT_EQ(EnvironmentBackends("bandit"), (std::vector<std::string>{"analytic"}));
  EXPECT_THROW(FindEnvironment("pendulum"), Error);
  EXPECT_THROW(FindBackend("bandit", "box2d"), Error);
}

TEST(EnvRegistry, EveryEntryAgreesWithTheEnvironmentItBuilds) {
  for (const EnvironmentEntry& entry : Environments()) {
    EXPECT_FALSE(entry.description.empty()) << entry.name;
    for (const EnvBackend& backend : entry.backends) {
      SCOPED_TRACE(entry.name + " " + backend.name);
      EnvOptions options;
      options.backend = backend.name;
      std::string why;
      EXPECT_TRUE(options.IsValid(entry.name, &why)) << why;  // the defaults are valid
      const auto env = MakeEnvironment(entry.name, options);
      const rl::EnvSpec& spec = env->spec();
      EXPECT_EQ(spec.name, entry.name);
      EXPECT_EQ(spec.backend, backend.name);
      EXPECT_EQ(spec.max_episode_steps, entry.max_episode_steps);
      EXPECT_EQ(spec.reward_threshold, entry.reward_threshold);
      EXPECT_FALSE(backend.description.empty());
      // The built-in environments publish their physical constants (a registered one may have
      // none: registry.hpp).
      const bool built_in = entry.name == "cartpole" || entry.name == "acrobot" ||
                            entry.name == "bandit";
      if (built_in) {
        EXPECT_FALSE(backend.constants().empty());
      }
      for (const EnvConstant& c : backend.constants()) {
        EXPECT_FALSE(c.text.empty()) << c.key;
        EXPECT_FALSE(c.description.empty()) << c.key;
      }
      // The parameters are schema fields, each with a description; raw when asked.
      for (const base::FieldInfo& f : EnvironmentParameters(entry.name, backend.name)) {
        EXPECT_NE(entry.parameters.Find(f.key), nullptr) << f.key;
        EXPECT_FALSE(f.description.empty()) << f.key;
      }
      options.max_episode_steps = 0;
      EXPECT_EQ(MakeEnvironment(entry.name, options)->spec().max_episode_steps, 0);
      options.max_episode_steps = 7;
      EXPECT_EQ(MakeEnvironment(entry.name, options)->spec().max_episode_steps, 7);
    }
  }
}

TEST(EnvRegistry, KeysThatDoNotApplyAreRefusedNamingTheKey) {
  auto why_of = [](const std::string& name, const EnvOptions& o) {
    std::string why;
    EXPECT_FALSE(o.IsValid(name, &why));
    EXPECT_THROW(MakeEnvironment(name, o), Error);
    return why;
  };
  EnvOptions o;
  o.Set("num_arms", 3);
  EXPECT_NE(why_of("cartpole", o).find("num_arms = 3: not a parameter of cartpole"),
            std::string::npos);
  o = EnvOptions{};
  o.Set("torque_noise_max", 0.5);
  EXPECT_NE(why_of("cartpole", o).find("torque_noise_max"), std::string::npos);
  o = EnvOptions{};
  o.Set("velocity_iterations", 8);  // box2d only
  EXPECT_NE(why_of("acrobot", o).find("velocity_iterations = 8"), std::string::npos);
  o.backend = "box2d";
  EXPECT_TRUE(o.IsValid("acrobot", nullptr));
  o = EnvOptions{};
  o.Set("substeps", 2);
  EXPECT_NE(why_of("bandit", o).find("substeps = 2"), std::string::npos);
  o = EnvOptions{};
  o.backend = "mujoco";
  EXPECT_NE(why_of("cartpole", o).find("backend = mujoco"), std::string::npos);
  EXPECT_NE(why_of("pendulum", EnvOptions{}).find("env = pendulum: unknown"), std::string::npos);
  o = EnvOptions{};
  o.Set("integrator", "rk45");
  EXPECT_NE(why_of("cartpole", o).find("rk45"), std::string::npos);
  EXPECT_NE(why_of("acrobot", o).find("acrobot uses rk4"), std::string::npos);
  o.Set("integrator", "rk4");
  EXPECT_TRUE(o.IsValid("acrobot", nullptr));
  o = EnvOptions{};
  o.Set("substeps", 3);  // too few for Box2D's rotation cap at Acrobot's speeds
  o.backend = "box2d";
  EXPECT_NE(why_of("acrobot", o).find("substeps = 3: too few"), std::string::npos);
  o = EnvOptions{};
  o.max_episode_steps = -2;
  EXPECT_NE(why_of("cartpole", o).find("max_episode_steps = -2: must be in [-1, 10000000]"),
            std::string::npos);
}

TEST(EnvRegistry, TheBanditPublishesItsOptimalArmInTheSpec) {
  EnvOptions o;
  o.Set("arm_probabilities", std::vector<double>{0.2, 0.9, 0.4});
  o.Set("num_arms", 3);
  EXPECT_EQ(MakeEnvironment("bandit", o)->spec().optimal_action, 1);
  EXPECT_FALSE(MakeEnvironment("cartpole")->spec().optimal_action.has_value());
}

TEST(Corridor, TheOptimalPolicyGetsTheKnownReturnAndNoPolicyDoesBetter) {
  for (int n : {2, 5, 9}) {
    testing::Corridor env({.num_cells = n});
    env.Reset(0);
    double total = 0.0;
    int steps = 0;
    for (bool done = false; !done; ++steps) {
      const rl::StepResult r = env.Step(1);  // always right
      total += r.reward;
      done = r.terminated;
      ASSERT_FALSE(r.truncated);
    }
    EXPECT_EQ(total, env.optimal_return());
    EXPECT_EQ(total, -(n - 1.0));
    EXPECT_EQ(steps, n - 1);
    // Random policies: every episode's return is at most the optimal one.
    std::mt19937_64 rng = base::MakeGenerator(static_cast<std::uint64_t>(n), 1);
    for (int episode = 0; episode < 50; ++episode) {
      env.Reset();
      double g = 0.0;
      for (bool done = false; !done;) {
        const rl::StepResult r = env.Step(base::UniformInt(rng, 2));
        g += r.reward;
        done = r.terminated;
      }
      EXPECT_LE(g, env.optimal_return());
    }
  }
  EXPECT_THROW(testing::Corridor({.num_cells = 1}), Error);
  testing::Corridor env;
  EXPECT_THROW(env.SetState(Eigen::VectorXd::Constant(1, 4.0)), Error);  // the goal cell
  EXPECT_THROW(env.SetState(Eigen::VectorXd::Constant(1, 1.5)), Error);
}

// The bandit's stream is integer arithmetic and exact comparisons only (no libm, no
// contraction), so its hash is the same on every platform: a golden value.
TEST(EnvDeterminism, BanditRolloutMatchesGoldenHash) {
  auto env = MakeEnvironment("bandit");
  // Recorded from the first run of this test (x86-64, libstdc++); any platform must match.
  EXPECT_EQ(testing::conformance::HashRollout(*env, 2024, 20000), 408207421916748515ULL);
}

// std::mt19937_64 is fully specified: the 10000th output of the default seed is fixed by the
// C++ standard ([rand.predef]); rkhs::base::SplitMix64 is a fixed bijection (value from its
// reference code).
TEST(EnvDeterminism, GeneratorsAreTheStandardOnes) {
  std::mt19937_64 g;
  g.discard(9999);
  EXPECT_EQ(g(), 9981545732273789042ULL);
  EXPECT_EQ(base::SplitMix64(0), 0xE220A8397B1DCDAFULL);
}

}  // namespace conformance_test
}  // namespace rkhs::envs
