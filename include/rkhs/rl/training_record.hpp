// rkhs/rl/training_record.hpp — a training run's returns against the environment's "solved"
// threshold: when it is first reached, from when it stays reached, and the final mean return.
// Every trainer (RKHS-PPO, REPS, MORE, PPO-clip) keeps these figures the same way, so their
// summary.json fields compare.
#pragma once

#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <vector>

#include "rkhs/base/enum_names.hpp"

namespace rkhs::rl {

/// How a training run ended: the same three outcomes for every trainer (RKHS-PPO, PPO-clip,
/// REPS, MORE), written to summary.json's status.
enum class TrainingStatus {
  kCompleted,  ///< ran its iteration / env-step budget
  kStopped,    ///< a callback stopped it (early stop, time limit); the result is usable
  kFailed,     ///< numerical failure (non-finite values, a failed solve); see the message
};
constexpr auto EnumNamesOf(TrainingStatus) {
  return base::EnumTable<TrainingStatus, 3>{"training status",
                                            {{{TrainingStatus::kCompleted, "completed"},
                                              {TrainingStatus::kStopped, "stopped"},
                                              {TrainingStatus::kFailed, "failed"}}}};
}

class ReturnTracker {
 public:
  /// threshold: NaN for none. final_window: how many of the last finished episodes
  /// final_mean_return averages (>= 1; default 10, INTERFACES.md's summary.json).
  explicit ReturnTracker(double threshold = std::numeric_limits<double>::quiet_NaN(),
                         int final_window = 10);

  /// Records iteration `iteration` (increasing), the env steps at its end and the returns of the
  /// episodes that ended during it; returns its mean return (NaN when none ended).
  double AddIteration(int iteration, std::int64_t env_steps,
                      const std::vector<double>& episode_returns);

  double threshold() const { return threshold_; }
  /// First iteration whose mean return >= threshold, and the env steps at its end.
  std::optional<int> iteration_to_threshold() const { return first_iteration_; }
  std::optional<std::int64_t> steps_to_threshold() const { return first_steps_; }
  /// First iteration k such that every iteration >= k that has a mean return has it >=
  /// threshold (iterations without finished episodes are skipped), and env steps at its end.
  std::optional<int> stays_solved_from_iteration() const;
  std::optional<std::int64_t> steps_stays_solved() const;
  /// Mean return of the last (up to) final_window finished episodes; NaN if none finished.
  double final_mean_return() const;
  std::int64_t episodes_finished() const { return episodes_finished_; }

 private:
  struct Point {
    int iteration;
    std::int64_t env_steps;
    double mean_return;
  };
  std::optional<std::size_t> StaysFrom() const;

  double threshold_;
  std::size_t final_window_;
  std::vector<Point> points_;
  std::deque<double> last_returns_;
  std::optional<int> first_iteration_;
  std::optional<std::int64_t> first_steps_;
  std::int64_t episodes_finished_ = 0;
};

}  // namespace rkhs::rl
