// rkhs/rl/time_limit.hpp — Gymnasium's TimeLimit wrapper (truncation is the wrapper's job, so that
// `terminated` means a true terminal state only).
#pragma once

#include <memory>

#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit_core.hpp"

namespace rkhs::rl {

/// Gymnasium's TimeLimit for a discrete environment: `truncated` on the step at which the count
/// reaches max_episode_steps (time_limit_core.hpp), and the checkpoint and ResetInRange of the
/// wrapped environment.
class TimeLimit final : public TimeLimitCore<TimeLimit, Environment, int> {
 public:
  static constexpr int kDefaultMaxEpisodeSteps = 500;  ///< CartPole-v1 and Acrobot-v1

  /// Throws rkhs::Error if env is null or max_episode_steps < 1.
  explicit TimeLimit(std::unique_ptr<Environment> env,
                     int max_episode_steps = kDefaultMaxEpisodeSteps)
      : TimeLimitCore(std::move(env), max_episode_steps, "TimeLimit") {}

  /// The step count ("time_limit.elapsed"), then the wrapped environment's fields.
  void TransferState(base::StateArchive& ar) override;
  Eigen::VectorXd ResetInRange(std::optional<std::uint64_t> seed, double low, double high) override;
};

}  // namespace rkhs::rl
