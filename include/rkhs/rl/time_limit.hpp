// rkhs/rl/time_limit.hpp — Gymnasium's TimeLimit wrapper (truncation is the wrapper's job, so that
// `terminated` means a true terminal state only).
#pragma once

#include <memory>

#include "rkhs/rl/environment.hpp"

namespace rkhs::rl {

/// which the count reaches max_episode_steps (also when that step is terminal: then both flags
/// are set). Stepping on after truncation is allowed and keeps `truncated` set, as in Gymnasium.
class TimeLimit final : public Environment {
 public:
  static constexpr int kDefaultMaxEpisodeSteps = 500;  ///< CartPole-v1 and Acrobot-v1

  /// Throws rkhs::Error if env is null or max_episode_steps < 1.
  explicit TimeLimit(std::unique_ptr<Environment> env,
                     int max_episode_steps = kDefaultMaxEpisodeSteps);

  const EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return env_->state(); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override { return env_->Observation(); }
  std::unique_ptr<Environment> Clone() const override;
  /// The step count ("time_limit.elapsed"), then the wrapped environment's fields.
  void TransferState(base::StateArchive& ar) override;
  Eigen::VectorXd ResetInRange(std::optional<std::uint64_t> seed, double low, double high) override;

  /// Steps taken since the last Reset / SetState.
  int elapsed_steps() const { return elapsed_; }
  /// The wrapped environment.
  Environment& inner() { return *env_; }
  const Environment& inner() const { return *env_; }

 private:
  std::unique_ptr<Environment> env_;
  EnvSpec spec_;
  int elapsed_ = 0;
};

}  // namespace rkhs::rl
