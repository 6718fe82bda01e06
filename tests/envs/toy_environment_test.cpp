// A new environment touches only its own file plus ONE registration line: this file defines a toy
// environment (a counter that walks up or down), its parameters struct with its own schema, and
// its registry entry, and registers it with the single RegisterEnvironment line below; nothing
// else in the library names it (no EnvOptions field, no list, no per-backend key copy). It is
// then built by name through MakeEnvironment with its parameters, validated (a bad key or a bad
// value is one clear error line naming the key), listed by the registry (Environments(), so the
// conformance checks that iterate the registry see it) and described by EnvSpecJson.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/envs/spec_json.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {
namespace toy_environment_test {


// The toy's parameters: the environment owns their keys, defaults and rules.
struct ToyParameters {
  int goal = 3;         ///< the episode terminates when the counter reaches +-goal
  double reward = 1.0;  ///< reward per step
  static const base::OptionSchema<ToyParameters>& Schema() {
    static const auto schema =
        base::OptionSchema<ToyParameters>()
            .Add("goal", &ToyParameters::goal, "terminate at |counter| = goal",
                 base::InRange(1, 100))
            .Add("reward", &ToyParameters::reward, "reward per step", base::Finite());
    return schema;
  }
};

// Action 1 adds one to the counter, action 0 subtracts one; observation = state = the counter.
class Toy final : public rl::Environment {
 public:
  explicit Toy(const ToyParameters& p) : p_(p) {
    spec_.name = "toy";
    spec_.backend = "analytic";
    spec_.obs_dim = 1;
    spec_.obs_low = Eigen::VectorXd::Constant(1, -p.goal);
    spec_.obs_high = Eigen::VectorXd::Constant(1, p.goal);
    spec_.num_actions = 2;
    spec_.state_dim = 1;
    spec_.state_names = {"counter"};
    spec_.observation_is_state = true;
  }
  const rl::EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t) override { return Reset(); }
  Eigen::VectorXd Reset() override {
    counter_ = 0;
    ready_ = true;
    done_ = false;
    return Observation();
  }
  rl::StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override {
    if (obs.size() != 1) throw Error(FieldValue("obs size", obs.size()) + ": must be 1");
    rl::CheckAction(action, 2);
    if (!ready_) throw Error("toy: Step before Reset");
    if (done_) throw Error("toy: Step after a terminal step; call Reset");
    counter_ += action == 1 ? 1 : -1;
    done_ = counter_ == p_.goal || counter_ == -p_.goal;
    obs(0) = counter_;
    return {.reward = p_.reward, .terminated = done_, .truncated = false};
  }
  Eigen::VectorXd state() const override { return Eigen::VectorXd::Constant(1, counter_); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& s) override {
    rl::CheckState(s, 1, "state");
    if (!(s(0) > -p_.goal && s(0) < p_.goal) || s(0) != std::floor(s(0)))
      throw Error(FieldValue("state[0]", s(0)) + ": must be an integer in (-goal, goal)");
    counter_ = static_cast<int>(s(0));
    ready_ = true;
    done_ = false;
  }
  Eigen::VectorXd Observation() const override { return state(); }
  std::unique_ptr<rl::Environment> Clone() const override { return std::make_unique<Toy>(*this); }

 private:
  ToyParameters p_;
  rl::EnvSpec spec_;
  int counter_ = 0;
  bool ready_ = false;
  bool done_ = false;
};

EnvironmentEntry ToyEntry() {
  EnvironmentEntry e;
  e.name = "toy";
  e.description = "a counter walking to +-goal (defined in a test)";
  e.parameters = EnvParameterSchema::Of<ToyParameters>();
  e.backends = {
      BackendOf<ToyParameters>("analytic", "exact integer steps",
                               [](const ToyParameters& p) { return std::make_unique<Toy>(p); })};
  e.max_episode_steps = 20;
  return e;
}

// The one registration line.
const bool kToyRegistered = RegisterEnvironment(ToyEntry());

TEST(ToyEnvironment, IsRegisteredAndBuiltByNameWithItsParameters) {
  ASSERT_TRUE(kToyRegistered);
  EXPECT_EQ(EnvironmentNames().back(), "toy");
  EnvOptions o;
  o.Set("goal", 2).Set("reward", -0.5);
  const auto env = MakeEnvironment("toy", o);
  EXPECT_EQ(env->spec().max_episode_steps, 20);  // the registered TimeLimit
  env->Reset(0);
  EXPECT_EQ(env->Step(1).reward, -0.5);
  EXPECT_TRUE(env->Step(1).terminated);  // goal 2 reached
  // Its parameters as every front end lists them ([env] keys, rkhs.make keywords).
  const auto fields = EnvironmentParameters("toy", "analytic");
  ASSERT_EQ(fields.size(), 2u);
  EXPECT_EQ(fields[0].key, "goal");
  EXPECT_EQ(fields[0].default_text, "3");
  const auto json = nlohmann::json::parse(EnvSpecJson("toy", o));
  EXPECT_EQ(json["name"], "toy");
  EXPECT_EQ(json["parameters"]["goal"], 2);
  EXPECT_EQ(json["parameters"]["reward"], -0.5);
  EXPECT_EQ(json["state_names"], nlohmann::json::array({"counter"}));
}

TEST(ToyEnvironment, ABadKeyOrValueIsOneLineNamingTheKey) {
  auto why_of = [](const EnvOptions& o) {
    std::string why;
    EXPECT_FALSE(o.IsValid("toy", &why));
    EXPECT_THROW(MakeEnvironment("toy", o), Error);
    EXPECT_EQ(why.find('\n'), std::string::npos) << why;
    return why;
  };
  EnvOptions o;
  o.Set("gaol", 2);
  EXPECT_EQ(why_of(o).rfind("gaol = 2: not a parameter of toy", 0), 0u) << why_of(o);
  o = EnvOptions{};
  o.Set("goal", 0);
  EXPECT_EQ(why_of(o).rfind("goal = 0: must be in [1, 100]", 0), 0u) << why_of(o);
  o = EnvOptions{};
  o.Set("goal", "many");
  EXPECT_EQ(why_of(o).rfind("goal = 'many'", 0), 0u) << why_of(o);
  o = EnvOptions{};
  o.Set("reward", "inf");
  EXPECT_EQ(why_of(o).rfind("reward = inf: must be finite", 0), 0u) << why_of(o);
  o = EnvOptions{};
  o.backend = "box2d";
  EXPECT_EQ(why_of(o).rfind("backend = box2d: not a backend of toy", 0), 0u) << why_of(o);
}

// The conformance suite (testing/env_conformance.hpp) runs on the toy as on every registered
// environment: conformance_test.cpp, in the same test executable (envs_tests), instantiates it
// over the registry when the tests are set up, after this file's registration line ran.
TEST(ToyEnvironment, IsInTheRegistryTheConformanceSuiteIterates) {
  bool found = false;
  for (const EnvironmentEntry& entry : Environments()) found = found || entry.name == "toy";
  EXPECT_TRUE(found);
}

}  // namespace toy_environment_test
}  // namespace rkhs::envs
