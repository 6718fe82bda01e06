// The options and parameter structs of rkhs::envs: every default is valid, every rule can fail
// (naming the field), and each schema reads back what it writes.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/bandit.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs {
namespace options_test {

template <typename O>
std::string WhyInvalid(const O& o) {
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  return why;
}

TEST(EnvsOptions, DefaultsAreValid) {
  std::string why;
  EXPECT_TRUE(CartPoleParams{}.IsValid(&why)) << why;
  EXPECT_TRUE(AcrobotParams{}.IsValid(&why)) << why;
  EXPECT_TRUE(CartPole::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(CartPoleBox2d::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(Acrobot::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(AcrobotBox2d::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(BernoulliBandit::Options{}.IsValid(&why)) << why;
  EXPECT_TRUE(EnvOptions::Schema().Validate(EnvOptions{}, &why)) << why;
  for (const std::string& name : EnvironmentNames()) {
    for (const std::string& backend : EnvironmentBackends(name)) {
      EnvOptions o;
      o.backend = backend;
      EXPECT_TRUE(o.IsValid(name, &why)) << name << " " << backend << ": " << why;
    }
  }
}

TEST(EnvsOptions, DefaultsAreGymnasiums) {
  const CartPole::Options cartpole;
  EXPECT_EQ(cartpole.integrator, EulerScheme::kExplicit);
  EXPECT_EQ(cartpole.substeps, 1);
  EXPECT_EQ(cartpole.params.tau, 0.02);
  EXPECT_EQ(CartPoleBox2d::Options{}.substeps, 1);
  EXPECT_EQ(CartPoleBox2d::Options{}.velocity_iterations, 4);
  EXPECT_EQ(CartPoleBox2d::Options{}.position_iterations, 0);
  EXPECT_EQ(Acrobot::Options{}.substeps, 1);
  EXPECT_EQ(AcrobotBox2d::Options{}.substeps, 10);
  EXPECT_EQ(AcrobotParams{}.dynamics, AcrobotEquations::kBook);
  EXPECT_EQ(AcrobotParams{}.dt, 0.2);
}

TEST(EnvsOptions, EveryRuleRefusesABadValueNamingTheField) {
  CartPoleParams cp;
  cp.masspole = -1;
  EXPECT_NE(WhyInvalid(cp).find("masspole = -1: must be > 0"), std::string::npos);
  cp = CartPoleParams{};
  cp.gravity = std::nan("");
  EXPECT_NE(WhyInvalid(cp).find("gravity = nan: must be finite"), std::string::npos);
  cp = CartPoleParams{};
  cp.reset_low = 0.1;
  EXPECT_NE(WhyInvalid(cp).find("need low < high"), std::string::npos);
  AcrobotParams ap;
  ap.torque_noise_max = -0.5;
  EXPECT_NE(WhyInvalid(ap).find("torque_noise_max = -0.5: must be >= 0"), std::string::npos);
  ap = AcrobotParams{};
  ap.link_moi = 0.0;
  EXPECT_NE(WhyInvalid(ap).find("link_moi = 0: must be > 0"), std::string::npos);
  CartPole::Options c;
  c.substeps = 0;
  EXPECT_NE(WhyInvalid(c).find("substeps = 0: must be in [1, 10000]"), std::string::npos);
  CartPoleBox2d::Options b;
  b.velocity_iterations = 0;
  EXPECT_NE(WhyInvalid(b).find("velocity_iterations = 0: must be in [1, 1000]"), std::string::npos);
  b = CartPoleBox2d::Options{};
  b.position_iterations = -1;
  EXPECT_NE(WhyInvalid(b).find("position_iterations = -1: must be in [0, 1000]"),
            std::string::npos);
  AcrobotBox2d::Options ab;
  ab.substeps = 5;  // Box2D's maximum rotation per step, a rule across params and options
  EXPECT_NE(WhyInvalid(ab).find("substeps = 5: too few"), std::string::npos);
  // The constructors refuse what IsValid refuses, naming the environment and backend.
  try {
    CartPoleBox2d env(b);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cartpole (box2d): position_iterations"),
              std::string::npos)
        << e.what();
  }
  BernoulliBandit::Options bandit;
  bandit.num_arms = 1;
  EXPECT_NE(WhyInvalid(bandit).find("num_arms = 1"), std::string::npos);
  std::string why;
  EnvOptions e;
  e.Set("torque_noise_max", std::nan(""));
  EXPECT_FALSE(e.IsValid("acrobot", &why));
  EXPECT_NE(why.find("torque_noise_max = nan: must be finite"), std::string::npos) << why;
  EXPECT_THROW(ReadParameters<AcrobotParameters>({{"torque_noise_max", "nan"}}), Error);
}

TEST(EnvsOptions, SchemasReadBackWhatTheyWrite) {
  // The keys every environment has; the rest are each environment's own parameters.
  EXPECT_EQ(EnvOptions::Schema().Keys(),
            (std::vector<std::string>{"backend", "max_episode_steps"}));
  for (const EnvironmentEntry& entry : Environments()) {
    for (const auto& f : entry.parameters.Fields()) EXPECT_FALSE(f.description.empty()) << f.key;
  }
  EXPECT_EQ(BanditParameters::Schema().Keys(),
            (std::vector<std::string>{"float32_observations", "num_arms", "arm_probabilities",
                                      "arm_seed"}));
  AcrobotParameters a;
  a.substeps = 7;
  a.torque_noise_max = 0.1 + 0.2;
  AcrobotParameters a_back;
  for (const auto& [key, text] : AcrobotParameters::Schema().Values(a))
    AcrobotParameters::Schema().Set(a_back, key, text);
  EXPECT_EQ(AcrobotParameters::Schema().Values(a_back), AcrobotParameters::Schema().Values(a));
  EXPECT_EQ(a_back.torque_noise_max, a.torque_noise_max);
  EXPECT_EQ(a_back.substeps, 7);
  BanditParameters b;
  b.arm_probabilities = {0.25, 1.0 / 3.0};
  b.arm_seed = 18446744073709551615ULL;
  EnvParameters texts;
  for (const auto& [key, text] : BanditParameters::Schema().Values(b)) texts[key] = text;
  const BanditParameters b_back = ReadParameters<BanditParameters>(texts);
  EXPECT_EQ(b_back.arm_probabilities, b.arm_probabilities);
  EXPECT_EQ(b_back.arm_seed, b.arm_seed);
  // EnvOptions::Set parses the generic keys at once and keeps the parameters as text.
  EnvOptions o;
  o.Set("backend", "box2d").Set("max_episode_steps", 9).Set("substeps", 7);
  EXPECT_EQ(o.backend, "box2d");
  EXPECT_EQ(o.max_episode_steps, 9);
  EXPECT_EQ(o.parameters, (EnvParameters{{"substeps", "7"}}));
  EXPECT_THROW(o.Set("max_episode_steps", "many"), Error);

  AcrobotParams p;
  AcrobotParams::Schema().Set(p, "dynamics", "nips");
  EXPECT_EQ(p.dynamics, AcrobotEquations::kNips);
  EXPECT_THROW(AcrobotParams::Schema().Set(p, "dynamics", "lagrange"), Error);
  CartPoleParams cp;
  CartPoleParams::Schema().Set(cp, "length_half_pole", "0.75");
  EXPECT_EQ(cp.length, 0.75);
  for (const auto& f : CartPoleParams::Schema().Fields()) EXPECT_FALSE(f.description.empty());
  for (const auto& f : AcrobotParams::Schema().Fields()) EXPECT_FALSE(f.description.empty());
}

}  // namespace options_test
}  // namespace rkhs::envs
