// rkhs/rl/training_record.hpp — a training run's returns against the environment's "solved"
// threshold: when it is first reached, from when it stays reached, and the final mean return.
// Every trainer (RKHS-PPO, REPS, MORE, PPO-clip) keeps these figures the same way, so their
// summary.json fields compare.
#pragma once

#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <variant>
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
  /// final_mean_return averages (>= 1; default 10, docs/interfaces.md's summary.json).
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

/// What every trainer's summary holds (RKHS-PPO's policy::Summary and PpoClip::Summary derive
/// from it and add their records): how the run ended, its budget, and its returns against the
/// "solved" threshold. TrainingSummaryFields is the one list of its summary.json / Python keys.
struct TrainingSummary {
  TrainingStatus status = TrainingStatus::kCompleted;
  std::string message;        ///< why it stopped or failed ("" when it completed)
  std::int64_t env_steps = 0;  ///< training transitions collected (evaluations excluded)
  double wall_seconds = 0.0;   ///< the whole Train call, evaluation included [s]
  double eval_seconds = 0.0;   ///< of which: evaluation episodes [s]
  /// The return threshold used (the options' or the environment's); NaN if none.
  double threshold = std::numeric_limits<double>::quiet_NaN();
  /// First iteration whose training mean_return >= threshold, and env steps / training wall
  /// time at its end (ReturnTracker's definitions).
  std::optional<int> iteration_to_threshold;
  std::optional<std::int64_t> steps_to_threshold;
  std::optional<double> wall_seconds_to_threshold;
  /// First iteration from which every iteration with a mean return stays >= threshold, and env
  /// steps / training wall time at its end.
  std::optional<int> stays_solved_from_iteration;
  std::optional<std::int64_t> steps_stays_solved;
  std::optional<double> wall_seconds_stays_solved;
  /// Mean return of the last (up to) 10 finished training episodes; NaN if none finished.
  double final_mean_return = std::numeric_limits<double>::quiet_NaN();
  /// The last finite evaluation return of the run; NaN if it never evaluated.
  double final_eval_return = std::numeric_limits<double>::quiet_NaN();
  std::int64_t episodes_finished = 0;

  /// True unless the run failed (a stopped run is usable).
  bool usable() const { return status != TrainingStatus::kFailed; }
  /// Copies the tracker's threshold figures and final return.
  void RecordReturns(const ReturnTracker& returns);
  /// The wall times at the threshold iterations and the last finite evaluation return, from the
  /// records (each with `iteration`, `wall_seconds` and `eval_return`).
  template <typename Record>
  void RecordIterations(const std::vector<Record>& records) {
    auto wall_at = [&](const std::optional<int>& k) -> std::optional<double> {
      if (!k) return std::nullopt;
      for (const Record& r : records)
        if (r.iteration == *k) return r.wall_seconds;
      return std::nullopt;
    };
    wall_seconds_to_threshold = wall_at(iteration_to_threshold);
    wall_seconds_stays_solved = wall_at(stays_solved_from_iteration);
    for (auto it = records.rbegin(); it != records.rend(); ++it)
      if (std::isfinite(it->eval_return)) {
        final_eval_return = it->eval_return;
        break;
      }
  }
};

/// A summary value: null (absent, or a non-finite real), an integer, a real or a text.
using SummaryValue = std::variant<std::monostate, std::int64_t, double, std::string>;

/// The one list of a training summary's keys and values, written by summary.json and by the
/// Python bindings' summary dict alike: training_status, training_message, iterations,
/// env_steps, train_seconds, eval_seconds, steps_per_second, threshold, iteration_to_threshold,
/// steps_to_threshold, wall_seconds_to_threshold, stays_solved_from_iteration,
/// steps_stays_solved, wall_seconds_stays_solved, final_mean_return, final_eval_return,
/// episodes_finished. `iterations` is the number of completed iterations.
std::vector<std::pair<std::string, SummaryValue>> TrainingSummaryFields(const TrainingSummary& s,
                                                                        std::size_t iterations);

}  // namespace rkhs::rl
