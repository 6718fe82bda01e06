#include "rkhs/rl/continuous_environment.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"

namespace rkhs::rl {

StepResult ContinuousEnvironment::Step(const Eigen::Ref<const Eigen::VectorXd>& action) {
  StepResult r;
  r.obs.resize(spec().obs_dim);
  const StepOutcome o = StepInto(action, r.obs);
  r.reward = o.reward;
  r.terminated = o.terminated;
  r.truncated = o.truncated;
  return r;
}

Eigen::VectorXd ClipAction(const Eigen::Ref<const Eigen::VectorXd>& action,
                           const ContinuousEnvSpec& spec) {
  if (action.size() != spec.action_dim)
    throw Error("action: " + std::to_string(action.size()) + " components, " + spec.name +
                " takes " + std::to_string(spec.action_dim));
  if (!action.allFinite()) throw Error("action: not finite");
  return action.cwiseMax(spec.action_low).cwiseMin(spec.action_high);
}

ContinuousTimeLimit::ContinuousTimeLimit(std::unique_ptr<ContinuousEnvironment> env,
                                         int max_episode_steps)
    : env_(std::move(env)) {
  if (!env_) throw Error("ContinuousTimeLimit: env is null");
  if (max_episode_steps < 1)
    throw Error(FieldValue("max_episode_steps", max_episode_steps) + ": must be >= 1");
  spec_ = env_->spec();
  spec_.max_episode_steps = max_episode_steps;
}

Eigen::VectorXd ContinuousTimeLimit::Reset(std::uint64_t seed) {
  elapsed_ = 0;
  return env_->Reset(seed);
}

Eigen::VectorXd ContinuousTimeLimit::Reset() {
  elapsed_ = 0;
  return env_->Reset();
}

StepOutcome ContinuousTimeLimit::StepInto(const Eigen::Ref<const Eigen::VectorXd>& action,
                                          Eigen::Ref<Eigen::VectorXd> obs) {
  StepOutcome out = env_->StepInto(action, obs);
  ++elapsed_;
  if (elapsed_ >= spec_.max_episode_steps) out.truncated = true;
  return out;
}

void ContinuousTimeLimit::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  env_->SetState(state);
  elapsed_ = 0;
}

std::unique_ptr<ContinuousEnvironment> ContinuousTimeLimit::Clone() const {
  auto copy = std::make_unique<ContinuousTimeLimit>(env_->Clone(), spec_.max_episode_steps);
  copy->elapsed_ = elapsed_;
  return copy;
}

}  // namespace rkhs::rl
