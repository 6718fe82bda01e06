// rkhs/rl/training_record.hpp — a training run's returns against the environment's "solved"
// threshold, and the final mean return. Two sets of figures, side by side:
//  * evaluation-based, Gymnasium's convention ("solved"): a policy is solved when the mean
//    return of at least 100 evaluation episodes (sampled actions) reaches the threshold;
//    steps_to_solved are the TRAINING env steps at the first such evaluation (evaluation
//    episodes are never training steps), stays_solved whether every later evaluation of the
//    run is at or above it. Only defined for runs evaluated with >= 100 episodes (null else).
//  * per-batch training means ("threshold", "batch stays"): the mean return of the training
//    episodes that finished in one iteration's batch; noisier and biased by the exploration
//    policy, kept beside the evaluation figures, named as such.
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
#include "rkhs/base/state_archive.hpp"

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
  /// First iteration k such that every iteration >= k that has a (per-batch training) mean
  /// return has it >= threshold (iterations without finished episodes are skipped), and env
  /// steps at its end. Not the evaluation-based "stays solved" (TrainingSummary::stays_solved).
  std::optional<int> batch_stays_from_iteration() const;
  std::optional<std::int64_t> steps_batch_stays() const;
  /// Mean return of the last (up to) final_window finished episodes; NaN if none finished.
  double final_mean_return() const;
  std::int64_t episodes_finished() const { return episodes_finished_; }
  /// Its state, for a checkpoint (threshold and window are the constructor's).
  void Transfer(base::StateArchive& ar);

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

/// The evaluation criterion's minimum: Gymnasium's convention averages 100 episodes.
inline constexpr int kSolvedEvalEpisodes = 100;

/// What every trainer's summary holds (RKHS-PPO's policy::Summary and PpoClip::Summary derive
/// from it and add their records): how the run ended, its budget, and its returns against the
/// "solved" threshold. TrainingSummaryFields is the one list of its summary.json / Python keys.
struct TrainingSummary {
  TrainingStatus status = TrainingStatus::kCompleted;
  std::string message;         ///< why it stopped or failed ("" when it completed)
  std::int64_t env_steps = 0;  ///< training transitions collected (evaluations excluded)
  double wall_seconds = 0.0;   ///< the whole Train call, evaluation included [s]
  double eval_seconds = 0.0;   ///< of which: evaluation episodes [s]
  /// The return threshold used (the options' or the environment's); NaN if none.
  double threshold = std::numeric_limits<double>::quiet_NaN();

  // ---- per-batch training means (ReturnTracker) ----
  /// First iteration whose per-batch training mean_return >= threshold, and env steps / wall
  /// time (records' wall_seconds, evaluation included) at its end.
  std::optional<int> iteration_to_threshold;
  std::optional<std::int64_t> steps_to_threshold;
  std::optional<double> wall_seconds_to_threshold;
  /// First iteration from which every iteration with a per-batch training mean stays >=
  /// threshold, and env steps / wall time (evaluation included) at its end.
  std::optional<int> batch_stays_from_iteration;
  std::optional<std::int64_t> steps_batch_stays;
  std::optional<double> wall_seconds_batch_stays;

  // ---- evaluation-based (Gymnasium's "solved"; RecordIterations) ----
  /// Episodes per evaluation (the trainer sets it; 0 when the run never evaluates).
  int eval_episodes = 0;
  /// True when eval_return is the greedy policy's (RKHS-PPO's eval.greedy): the criterion,
  /// defined on sampled actions, does not apply.
  bool eval_greedy = false;
  /// Iterations with a finite eval_return.
  std::int64_t evaluations = 0;
  /// The first evaluation whose mean return >= threshold: its iteration, the TRAINING env
  /// steps at it, and the training wall time at it (records' wall_seconds minus the evaluation
  /// seconds up to and including it). Null when not solved or the criterion does not apply
  /// (SolvedCriterionApplies).
  std::optional<int> iteration_solved;
  std::optional<std::int64_t> steps_to_solved;
  std::optional<double> wall_seconds_to_solved;
  /// Solved and every later evaluation of the run >= threshold (false: not solved, or a later
  /// evaluation dipped); null when the criterion does not apply.
  std::optional<bool> stays_solved;

  /// Mean return of the last (up to) 10 finished training episodes; NaN if none finished.
  double final_mean_return = std::numeric_limits<double>::quiet_NaN();
  /// The last finite evaluation return of the run; NaN if it never evaluated.
  double final_eval_return = std::numeric_limits<double>::quiet_NaN();
  /// The last finite greedy evaluation return (eval.report_greedy); NaN if none.
  double final_eval_greedy_return = std::numeric_limits<double>::quiet_NaN();
  std::int64_t episodes_finished = 0;

  /// True unless the run failed (a stopped run is usable).
  bool usable() const { return status != TrainingStatus::kFailed; }
  /// The evaluation criterion applies: a threshold, >= 100 episodes per evaluation, sampled
  /// actions.
  bool SolvedCriterionApplies() const {
    return !std::isnan(threshold) && eval_episodes >= kSolvedEvalEpisodes && !eval_greedy;
  }
  /// Copies the tracker's threshold figures and final return.
  void RecordReturns(const ReturnTracker& returns);
  /// From the records (each with `iteration`, `wall_seconds`, `eval_return`,
  /// `eval_greedy_return`, and optionally `eval_seconds`): the wall times at the per-batch
  /// threshold iterations, the last finite evaluation returns, and the evaluation-based
  /// figures (threshold and eval_episodes must be set before).
  template <typename Record>
  void RecordIterations(const std::vector<Record>& records) {
    auto wall_at = [&](const std::optional<int>& k) -> std::optional<double> {
      if (!k) return std::nullopt;
      for (const Record& r : records)
        if (r.iteration == *k) return r.wall_seconds;
      return std::nullopt;
    };
    wall_seconds_to_threshold = wall_at(iteration_to_threshold);
    wall_seconds_batch_stays = wall_at(batch_stays_from_iteration);
    final_eval_return = std::numeric_limits<double>::quiet_NaN();
    final_eval_greedy_return = std::numeric_limits<double>::quiet_NaN();
    evaluations = 0;
    iteration_solved.reset();
    steps_to_solved.reset();
    wall_seconds_to_solved.reset();
    stays_solved.reset();
    const bool applies = SolvedCriterionApplies();
    double eval_time = 0.0;
    bool dipped = false;
    for (const Record& r : records) {
      if constexpr (requires { r.eval_seconds; }) eval_time += r.eval_seconds;
      if (std::isfinite(r.eval_greedy_return)) final_eval_greedy_return = r.eval_greedy_return;
      if (!std::isfinite(r.eval_return)) continue;
      ++evaluations;
      final_eval_return = r.eval_return;
      if (!applies) continue;
      if (!iteration_solved) {
        if (r.eval_return >= threshold) {
          iteration_solved = r.iteration;
          steps_to_solved = r.env_steps;
          wall_seconds_to_solved = r.wall_seconds - eval_time;
        }
      } else if (r.eval_return < threshold) {
        dipped = true;
      }
    }
    if (applies) stays_solved = iteration_solved.has_value() && !dipped;
  }
};

/// A summary value: null (absent, or a non-finite real), a boolean, an integer, a real or a
/// text.
using SummaryValue = std::variant<std::monostate, bool, std::int64_t, double, std::string>;

/// The one list of a training summary's keys and values, written by summary.json and by the
/// Python bindings' summary dict alike: training_status, training_message, iterations,
/// env_steps, train_seconds, eval_seconds, steps_per_second, threshold; the per-batch training
/// figures iteration_to_threshold, steps_to_threshold, wall_seconds_to_threshold,
/// batch_stays_from_iteration, steps_batch_stays, wall_seconds_batch_stays; the evaluation
/// figures eval_episodes, evaluations, iteration_solved, steps_to_solved,
/// wall_seconds_to_solved, stays_solved (a boolean or null); final_mean_return,
/// final_eval_return, final_eval_greedy_return, episodes_finished. `iterations` is the number
/// of completed iterations.
std::vector<std::pair<std::string, SummaryValue>> TrainingSummaryFields(const TrainingSummary& s,
                                                                        std::size_t iterations);

}  // namespace rkhs::rl
