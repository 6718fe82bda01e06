// rkhs/rl/callbacks.hpp — what every trainer reports per iteration, and the observers attached
// to a training run (as ensmallen's callbacks): logging, early stopping and time limits are
// callbacks, not code inside the trainers.
//
// A trainer's per-iteration record derives from TrainingRecord (RKHS-PPO's IterationSummary,
// later REPS', MORE's and PPO-clip's); Callback<Record> observes it. The stopping rules read only
// TrainingRecord's fields, so EarlyStopOnReturn<R> and WallTimeLimit<R> work for every trainer.
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/state_archive.hpp"
#include "rkhs/base/transitions.hpp"

namespace rkhs::rl {

/// The fields every trainer's iteration record has. NaN marks a value that does not exist for
/// this iteration.
struct TrainingRecord {
  int iteration = 0;           ///< k, from 1
  std::int64_t env_steps = 0;  ///< training transitions collected so far (after this iteration)
  double wall_seconds = 0.0;   ///< since training started, including evaluation [s]
  /// Mean undiscounted return of the training episodes that ended during this iteration (an
  /// episode begun in an earlier iteration counts whole); NaN if none ended.
  double mean_return = std::numeric_limits<double>::quiet_NaN();
  /// Mean return of the policy this iteration produced on the evaluation episodes
  /// (rl::MonteCarloEvaluate, sampled actions); NaN on iterations without evaluation.
  double eval_return = std::numeric_limits<double>::quiet_NaN();
  /// The greedy policy's mean return on the same evaluation episodes (same seeds) when the
  /// trainer is asked to report it (eval.report_greedy); NaN otherwise.
  double eval_greedy_return = std::numeric_limits<double>::quiet_NaN();
};

/// A record's common fields in a checkpoint (rkhs/base/state_archive.hpp).
void TransferRecord(base::StateArchive& ar, TrainingRecord& r);

enum class CallbackAction { kContinue, kStop };

/// An observer called after every iteration; returning kStop ends training (the trainer's
/// status says "stopped", with StopReason() as its message).
template <typename Record = TrainingRecord>
class Callback {
 public:
  virtual ~Callback() = default;
  virtual CallbackAction OnIteration(const Record& record) = 0;
  /// Called with each iteration's rollout before it is used (raw observations; done = 1 only
  /// for terminal states). Default: nothing.
  virtual void OnRollout(int /*iteration*/, const base::Transitions& /*data*/) {}
  /// Called once when a trainer resumes from a checkpoint, before its next iteration, with
  /// the records of the iterations the checkpoint holds (OnIteration is not called for them).
  /// Default: nothing.
  virtual void OnResume(const std::vector<Record>& /*records*/) {}
  /// Why the callback stopped training.
  virtual std::string StopReason() const { return "stopped by a callback"; }
};

/// The ten columns every trainer's metrics.csv begins with (docs/interfaces.md "Results
/// folder"): iteration, env_steps, wall_seconds, step_size, mean_return, eval_return, kl, then
/// policy_rkhs_norm, q_solver_iterations, q_relative_residual, which are NaN for a trainer
/// without an RKHS policy and a Q solve (PPO-clip, the episodic searches), so that every
/// trainer's runs plot on one figure. `step_size` and `kl` say what those mean for the trainer.
template <typename Record>
std::vector<base::Column<Record>> TrainingColumns(std::function<double(const Record&)> step_size,
                                                  std::function<double(const Record&)> kl) {
  using R = Record;
  const auto nan = [](const R&) { return std::numeric_limits<double>::quiet_NaN(); };
  return {
      base::Integer<R>("iteration", [](const R& r) { return r.iteration; }),
      base::Integer<R>("env_steps", [](const R& r) { return static_cast<double>(r.env_steps); }),
      base::Seconds<R>("wall_seconds", [](const R& r) { return r.wall_seconds; }),
      base::Real<R>("step_size", std::move(step_size)),
      base::Real<R>("mean_return", [](const R& r) { return r.mean_return; }),
      base::Real<R>("eval_return", [](const R& r) { return r.eval_return; }),
      base::Real<R>("kl", std::move(kl)),
      base::Real<R>("policy_rkhs_norm", nan),
      base::Real<R>("q_solver_iterations", nan),
      base::Real<R>("q_relative_residual", nan)};
}

/// Writes one CSV row per iteration (base::RecordCsv: header first, each row flushed and
/// checked, so a killed run leaves the rows it finished and a failed write fails the run).
/// Every metrics.csv of a trainer is one of these over its record's column table. Never stops
/// training.
template <typename Record>
class CsvCallback : public Callback<Record> {
 public:
  /// Opens (truncates) `path`; throws rkhs::Error naming it if it cannot be written.
  CsvCallback(std::string path, base::ColumnTable<Record> table, bool include_timings = true)
      : csv_(std::move(path), std::move(table), include_timings) {}
  CallbackAction OnIteration(const Record& record) override {
    csv_.Append(record);
    return CallbackAction::kContinue;
  }
  /// The restored records' rows (the file was opened afresh: a resumed run's metrics.csv then
  /// holds exactly the rows of a run that never stopped).
  void OnResume(const std::vector<Record>& records) override {
    for (const Record& r : records) csv_.Append(r);
  }
  /// Closes the file, checking the close (rkhs::Error naming the path on failure).
  void Close() { csv_.Close(); }

 private:
  base::RecordCsv<Record> csv_;
};

/// The rule of EarlyStopOnReturn: true once `value` (mean_return, or eval_return when use_eval)
/// has been >= threshold for `patience` consecutive iterations that report it (iterations where
/// it is NaN neither count nor reset the run).
class EarlyStopRule {
 public:
  /// Throws rkhs::Error if threshold is not finite or patience < 1.
  EarlyStopRule(double threshold, int patience, bool use_eval);
  bool Update(const TrainingRecord& record);
  std::string Reason() const;

 private:
  double threshold_;
  int patience_;
  bool use_eval_;
  int run_ = 0;
  int stopped_at_ = 0;
};

/// The rule of WallTimeLimit: true for the iteration during which wall_seconds first reached
/// `seconds`.
class WallTimeRule {
 public:
  /// Throws rkhs::Error unless seconds is finite and > 0.
  explicit WallTimeRule(double seconds);
  bool Update(const TrainingRecord& record);
  std::string Reason() const;

 private:
  double seconds_;
  double at_ = 0.0;
};

/// Stops once the return has reached a threshold for `patience` iterations (EarlyStopRule).
template <typename Record = TrainingRecord>
class EarlyStopOnReturn final : public Callback<Record> {
 public:
  EarlyStopOnReturn(double threshold, int patience, bool use_eval = false)
      : rule_(threshold, patience, use_eval) {}
  CallbackAction OnIteration(const Record& record) override {
    return rule_.Update(record) ? CallbackAction::kStop : CallbackAction::kContinue;
  }
  /// The rule's count rebuilt from the restored records (none of them stopped the run).
  void OnResume(const std::vector<Record>& records) override {
    for (const Record& r : records) rule_.Update(r);
  }
  std::string StopReason() const override { return rule_.Reason(); }

 private:
  EarlyStopRule rule_;
};

/// Stops after the iteration during which the wall time first reached a limit (WallTimeRule).
template <typename Record = TrainingRecord>
class WallTimeLimit final : public Callback<Record> {
 public:
  explicit WallTimeLimit(double seconds) : rule_(seconds) {}
  CallbackAction OnIteration(const Record& record) override {
    return rule_.Update(record) ? CallbackAction::kStop : CallbackAction::kContinue;
  }
  std::string StopReason() const override { return rule_.Reason(); }

 private:
  WallTimeRule rule_;
};

}  // namespace rkhs::rl
