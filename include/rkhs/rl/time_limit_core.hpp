// rkhs/rl/time_limit_core.hpp — the step counter of Gymnasium's TimeLimit, written once for both
// environment interfaces (rl::TimeLimit over rl::Environment, rl::ContinuousTimeLimit over
// rl::ContinuousEnvironment): `truncated` on the max_episode_steps-th step since the last Reset /
// SetState (also when that step is terminal: then both flags are set); stepping on after
// truncation keeps `truncated` set, as in Gymnasium.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <utility>

#include "rkhs/base/error.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::rl {

/// Derived (the final wrapper, CRTP: Clone makes one) wraps an owned Base; Action is the type
/// StepInto takes.
template <class Derived, class Base, class Action>
class TimeLimitCore : public Base {
 public:
  using Spec = std::remove_cvref_t<decltype(std::declval<const Base&>().spec())>;

  /// Throws rkhs::Error if env is null or max_episode_steps < 1.
  TimeLimitCore(std::unique_ptr<Base> env, int max_episode_steps, const char* who)
      : env_(std::move(env)) {
    if (!env_) throw Error(std::string(who) + ": env is null");
    if (max_episode_steps < 1)
      throw Error(FieldValue("max_episode_steps", max_episode_steps) + ": must be >= 1");
    spec_ = env_->spec();
    spec_.max_episode_steps = max_episode_steps;
  }

  const Spec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override {
    elapsed_ = 0;
    return env_->Reset(seed);
  }
  Eigen::VectorXd Reset() override {
    elapsed_ = 0;
    return env_->Reset();
  }
  StepOutcome StepInto(Action action, Eigen::Ref<Eigen::VectorXd> obs) override {
    StepOutcome out = env_->StepInto(action, obs);
    ++elapsed_;
    if (elapsed_ >= spec_.max_episode_steps) out.truncated = true;
    return out;
  }
  Eigen::VectorXd state() const override { return env_->state(); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override {
    env_->SetState(state);
    elapsed_ = 0;
  }
  Eigen::VectorXd Observation() const override { return env_->Observation(); }
  /// A deep copy, the step count included.
  std::unique_ptr<Base> Clone() const override {
    auto copy = std::make_unique<Derived>(env_->Clone(), spec_.max_episode_steps);
    copy->elapsed_ = elapsed_;
    return copy;
  }

  /// Steps taken since the last Reset / SetState.
  int elapsed_steps() const { return elapsed_; }
  /// The wrapped environment.
  Base& inner() { return *env_; }
  const Base& inner() const { return *env_; }

 protected:
  std::unique_ptr<Base> env_;
  Spec spec_;
  int elapsed_ = 0;
};

}  // namespace rkhs::rl
