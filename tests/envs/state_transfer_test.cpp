// rl::Environment::TransferState (an environment's dynamic state saved and loaded, Python's
// pickle of rkhs.Env) and ResetInRange (Gymnasium's reset options low / high) on every
// environment and backend of the registry.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs {
namespace state_transfer_test {

// Every (environment, backend), with options whose steps draw from the generator where the
// environment has such draws (Acrobot's torque noise; the bandit's rewards always do).
std::vector<std::pair<std::string, EnvOptions>> Cases() {
  std::vector<std::pair<std::string, EnvOptions>> cases;
  for (const std::string name : {"cartpole", "acrobot", "bandit"}) {
    for (const std::string& backend : EnvironmentBackends(name)) {
      EnvOptions o;
      o.backend = backend;
      if (name == "acrobot") o.Set("torque_noise_max", 0.5);
      if (name == "cartpole") o.max_episode_steps = 40;  // truncations within the run
      cases.emplace_back(name, o);
    }
  }
  return cases;
}

// Steps `env` with the fixed action sequence a_t = (t * 7 + 3) mod A for `steps` steps,
// resetting without a seed after every episode; returns every observation and reward.
std::vector<double> Record(rl::Environment& env, int steps) {
  std::vector<double> out;
  const int A = env.spec().num_actions;
  Eigen::VectorXd obs(env.spec().obs_dim);
  for (int t = 0; t < steps; ++t) {
    const rl::StepOutcome o = env.StepInto((t * 7 + 3) % A, obs);
    out.insert(out.end(), obs.data(), obs.data() + obs.size());
    out.push_back(o.reward);
    out.push_back(o.terminated ? 1.0 : 0.0);
    out.push_back(o.truncated ? 1.0 : 0.0);
    if (o.terminated || o.truncated) {
      const Eigen::VectorXd first = env.Reset();
      out.insert(out.end(), first.data(), first.data() + first.size());
    }
  }
  return out;
}

TEST(EnvStateTransfer, ALoadedEnvironmentContinuesBitForBitAcrossResets) {
  for (const auto& [name, options] : Cases()) {
    SCOPED_TRACE(name + " " + options.backend);
    auto env = MakeEnvironment(name, options);
    env->Reset(12345);
    Record(*env, 23);  // mid-episode, generator advanced
    base::StateArchive saved = base::StateArchive::ForSaving();
    env->TransferState(saved);
    // A fresh environment of the same options, reset elsewhere, then loaded.
    auto copy = MakeEnvironment(name, options);
    copy->Reset(999);
    base::StateArchive loading = base::StateArchive::ForLoading(saved.bytes(), "test");
    copy->TransferState(loading);
    loading.ExpectEnd();
    EXPECT_EQ(copy->state(), env->state());
    const std::vector<double> a = Record(*env, 300), b = Record(*copy, 300);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i)
      ASSERT_TRUE(a[i] == b[i] || (std::isnan(a[i]) && std::isnan(b[i]))) << "entry " << i;
  }
}

TEST(EnvStateTransfer, SavesTheStateBeforeTheFirstResetAndRefusesAnotherEnvironmentsBytes) {
  auto fresh = MakeEnvironment("cartpole");
  base::StateArchive saved = base::StateArchive::ForSaving();
  fresh->TransferState(saved);
  auto copy = MakeEnvironment("cartpole");
  base::StateArchive loading = base::StateArchive::ForLoading(saved.bytes(), "test");
  copy->TransferState(loading);
  Eigen::VectorXd obs(4);
  EXPECT_THROW(copy->StepInto(0, obs), Error);  // still "Step before Reset"
  // The bandit's fields are not CartPole's: a named error, not a misread.
  auto bandit = MakeEnvironment("bandit");
  base::StateArchive wrong = base::StateArchive::ForLoading(saved.bytes(), "test");
  try {
    bandit->TransferState(wrong);
    ADD_FAILURE() << "loaded CartPole's state into the bandit";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("test"), std::string::npos) << e.what();
  }
}

// The reference: the same environment built with reset_low / reset_high set to (low, high) and
// reset with the same seed (the parameters' path, independent of ResetInRange's override).
TEST(EnvResetInRange, DrawsAsTheEnvironmentWithThatResetRange) {
  for (const std::string name : {"cartpole", "acrobot"}) {
    for (const std::string& backend : EnvironmentBackends(name)) {
      SCOPED_TRACE(name + " " + backend);
      EnvOptions o;
      o.backend = backend;
      EnvOptions ranged = o;
      ranged.Set("reset_low", -0.3);
      ranged.Set("reset_high", 0.2);
      auto env = MakeEnvironment(name, o), reference = MakeEnvironment(name, ranged);
      EXPECT_EQ(env->ResetInRange(7, -0.3, 0.2), reference->Reset(7));
      EXPECT_EQ(env->state(), reference->state());
      // Without a seed the generator goes on, as Reset() does.
      EXPECT_EQ(env->ResetInRange(std::nullopt, -0.3, 0.2), reference->Reset());
      // The range's bounds hold, and the next plain Reset uses the default range again.
      for (int k = 0; k < 50; ++k) {
        env->ResetInRange(std::nullopt, -0.3, 0.2);
        const Eigen::VectorXd s = env->state();
        EXPECT_TRUE((s.array() >= -0.3 - 1e-7).all() && (s.array() <= 0.2 + 1e-7).all());
      }
      auto plain = MakeEnvironment(name, o);
      env->Reset(11);
      plain->Reset(11);
      EXPECT_EQ(env->state(), plain->state());
      // low == high is allowed (every component is low, as numpy's uniform gives).
      env->ResetInRange(3, 0.01, 0.01);
      EXPECT_TRUE(
          (env->state().array() == (name == "acrobot" ? rl::RoundToFloat32(0.01) : 0.01)).all());
    }
  }
}

TEST(EnvResetInRange, RefusesBadBoundsAndEnvironmentsWithoutTheDraw) {
  auto env = MakeEnvironment("cartpole");
  auto message = [&](double low, double high) {
    try {
      env->ResetInRange(1, low, high);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(0.2, 0.1).find("options['low'] = 0.2 > options['high'] = 0.1: low must be"),
            std::string::npos)
      << message(0.2, 0.1);
  EXPECT_NE(message(std::numeric_limits<double>::quiet_NaN(), 0.1).find("options['low']"),
            std::string::npos);
  EXPECT_NE(message(0.0, std::numeric_limits<double>::infinity()).find("options['high']"),
            std::string::npos);
  auto bandit = MakeEnvironment("bandit");
  try {
    bandit->ResetInRange(1, -0.1, 0.1);
    ADD_FAILURE() << "the bandit accepted reset bounds";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'low' / 'high' do not apply"), std::string::npos)
        << e.what();
  }
}

TEST(EnvRegistry, ResolvesIdsWithAndWithoutTheNamespace) {
  EXPECT_EQ(ResolveEnvironmentName("cartpole"), "cartpole");
  EXPECT_EQ(ResolveEnvironmentName("CartPole-v1"), "cartpole");
  EXPECT_EQ(ResolveEnvironmentName("rkhs/CartPole-v1"), "cartpole");
  EXPECT_EQ(ResolveEnvironmentName("rkhs/Acrobot-v1"), "acrobot");
  EXPECT_EQ(ResolveEnvironmentName("Bandit-v0"), "bandit");
  EXPECT_EQ(EnvironmentId("cartpole"), "CartPole-v1");
  try {
    ResolveEnvironmentName("CartPole-v0");
    ADD_FAILURE() << "resolved another version";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("cartpole (CartPole-v1)"), std::string::npos) << e.what();
  }
}

}  // namespace state_transfer_test
}  // namespace rkhs::envs
