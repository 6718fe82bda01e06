#include "rkhs/rl/time_limit.hpp"

#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"

namespace rkhs::rl {

// ---- TimeLimit ----------------------------------------------------------------------------------

TimeLimit::TimeLimit(std::unique_ptr<Environment> env, int max_episode_steps)
    : env_(std::move(env)) {
  if (!env_) throw Error("TimeLimit: env is null");
  if (max_episode_steps < 1) {
    throw Error(FieldValue("max_episode_steps", max_episode_steps) + ": must be >= 1");
  }
  spec_ = env_->spec();
  spec_.max_episode_steps = max_episode_steps;
}

Eigen::VectorXd TimeLimit::Reset(std::uint64_t seed) {
  elapsed_ = 0;
  return env_->Reset(seed);
}

Eigen::VectorXd TimeLimit::Reset() {
  elapsed_ = 0;
  return env_->Reset();
}

StepOutcome TimeLimit::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  StepOutcome out = env_->StepInto(action, obs);
  ++elapsed_;
  if (elapsed_ >= spec_.max_episode_steps) out.truncated = true;
  return out;
}

void TimeLimit::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  env_->SetState(state);
  elapsed_ = 0;
}

void TimeLimit::TransferState(base::StateArchive& ar) {
  ar.Field("time_limit.elapsed", elapsed_);
  env_->TransferState(ar);
}

Eigen::VectorXd TimeLimit::ResetInRange(std::optional<std::uint64_t> seed, double low,
                                        double high) {
  Eigen::VectorXd obs = env_->ResetInRange(seed, low, high);
  elapsed_ = 0;
  return obs;
}

std::unique_ptr<Environment> TimeLimit::Clone() const {
  auto copy = std::make_unique<TimeLimit>(env_->Clone(), spec_.max_episode_steps);
  copy->elapsed_ = elapsed_;
  return copy;
}

}  // namespace rkhs::rl
