// rkhs/policy/training_callbacks.hpp — per-iteration records of RKHS-PPO and the observers attached
// to a training run (as ensmallen's callbacks): a CSV logger writing docs/interfaces.md's
// metrics columns, an early stop at a return threshold, and a wall-time limit.
#pragma once

#include <cstdint>
#include <fstream>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/transitions.hpp"
#include "rkhs/rl/callbacks.hpp"

namespace rkhs::policy {

/// One iteration k of RKHS-PPO: roll out pi_k, fit Q_hat_k, step to pi_{k+1}. One row of
/// metrics.csv. NaN marks a value that does not exist for this iteration.
/// The rl::TrainingRecord fields: iteration k (from 1), env_steps after this rollout,
/// wall_seconds since Train started, mean_return of the training episodes that ended in this
/// rollout, eval_return of pi_{k+1} (the policy this iteration produced).
struct IterationSummary : rl::TrainingRecord {
  double step_size = 0.0;         ///< Delta_k
  double kl = 0.0;                ///< mean over the iteration's states of KL(pi_{k+1} || pi_k)
  double policy_rkhs_norm = 0.0;  ///< ||f_{k+1}||_H (see SoftmaxPolicy)
  int q_solver_iterations = 0;    ///< SolveReport::iterations of the Q fit
  double q_relative_residual = std::numeric_limits<double>::quiet_NaN();
  bool q_solver_converged = false;
  int episodes_finished = 0;     ///< training episodes that ended during this iteration
  std::int64_t num_centers = 0;  ///< centres stored in f_{k+1}
  int samples = 0;               ///< n_k, transitions collected this iteration
  double mean_reward = 0.0;      ///< mean reward per transition of this rollout (bandit: per pull)
  double policy_entropy = 0.0;   ///< mean over the iteration's states of H(pi_k(. | s)) [nats]
  double policy_rkhs_norm_bound = 0.0;  ///< sum_k |Delta_k| ||Q_hat_k||, see SoftmaxPolicy
  double compression_sup_error = 0.0;   ///< PolicyStepReport::sup_error of this step
  /// Transitions in the Q fit: n_k on-policy, the replay window's size with replay.
  std::int64_t fit_samples = 0;
  /// ||Q_hat_k||_H in Q_hat_k's own RKHS (its kernel and standardizer): sqrt(sum_j c_j
  /// Q_hat_k(w_j)) by the reproducing property; NaN when no Q_hat_k was fitted. With per-batch
  /// or running standardization every Q_hat_k has its own RKHS (open problem (b)).
  /// With training.q_baseline = state-value it is the norm of the action part Q_hat_k - V_hat_k
  /// (the function the step adds), not of Q_hat_k.
  double q_rkhs_norm = std::numeric_limits<double>::quiet_NaN();
  /// 1 when policy_rkhs_norm is exact (every term of f in one RKHS: standardize = first-batch or
  /// none, a fixed or the frozen median bandwidth, no dictionary change), 0 when it is the
  /// approximate formula of SoftmaxPolicy (terms with different standardizers).
  bool policy_rkhs_norm_exact = true;
  double q_seconds = 0.0;        ///< the Q fit [s]
  double rollout_seconds = 0.0;  ///< the rollout [s]
  double eval_seconds = 0.0;     ///< the evaluation episodes of this iteration [s]
  /// This iteration's training wall time (rollout, fits, steps; evaluation excluded) [s]: the
  /// cost per iteration.
  double train_seconds = 0.0;
  /// eval.q_check_states > 0 (landmark representation): Q_hat_k against a Monte-Carlo
  /// Q^{pi_k} at states of an episode of pi_k, every action: the mean of Q_hat - Q_MC (with the
  /// state-value baseline Q_hat includes V_hat), the RMS error of the advantages Q - mean_a Q
  /// (what the softmax step sees), the RMS of the Monte-Carlo advantages themselves, and the
  /// mean standard error of the Monte-Carlo means. NaN when not checked.
  double q_check_bias = std::numeric_limits<double>::quiet_NaN();
  double q_check_advantage_rmse = std::numeric_limits<double>::quiet_NaN();
  double q_check_advantage_scale = std::numeric_limits<double>::quiet_NaN();
  double q_check_stderror = std::numeric_limits<double>::quiet_NaN();
  /// Landmark representation: the fraction of this rollout's pairs (s, a) that stay outside the
  /// span after the dictionary's growth, i.e. whose ALD residual k(s,s) - k^T K^-1 k still
  /// exceeds landmarks.ald_threshold because the dictionary is full (0 while it can grow), and
  /// the mean of that residual over the rollout's pairs relative to k(s,s) (0 = every pair in
  /// the span, 1 = orthogonal to it). NaN for the other representations.
  double span_miss_fraction = std::numeric_limits<double>::quiet_NaN();
  double span_residual_mean = std::numeric_limits<double>::quiet_NaN();
  /// Landmark representation with landmarks.when_full = replace: the atoms replaced in this
  /// iteration (stale atoms removed for the batch's misses) and the mean KL(pi' || pi) on the
  /// batch's states that projecting f onto the new span cost (0 when nothing was replaced).
  /// 0 and NaN for the other representations.
  int atoms_replaced = 0;
  double replacement_kl = std::numeric_limits<double>::quiet_NaN();
  /// Actions taken in this rollout, per action (a bandit's arm pulls).
  std::vector<std::int64_t> action_counts;
};

/// Every field of a record in a checkpoint (rkhs/base/state_archive.hpp).
void TransferRecord(base::StateArchive& ar, IterationSummary& r);

using rl::CallbackAction;
/// An observer of RKHS-PPO's iterations (rl::Callback; OnRollout sees raw states, done = 1 only
/// for terminal states, next_actions and next_action_probs from pi_k).
using IterationCallback = rl::Callback<IterationSummary>;
/// Stops once mean_return (or eval_return) stayed >= a threshold for `patience` iterations.
using EarlyStopOnReturn = rl::EarlyStopOnReturn<IterationSummary>;
/// Stops after the iteration during which wall_seconds first reached a limit.
using WallTimeLimit = rl::WallTimeLimit<IterationSummary>;

/// The one table of metrics.csv's columns for RKHS-PPO's iterations: the ten of
/// docs/interfaces.md first, then the extras, in this order (a base::ColumnTable; the ppo and
/// irl-continuous kinds, CsvLogger and the Python bindings' records read it).
const base::ColumnTable<IterationSummary>& MetricsTable();
/// metrics.csv columns: the names of MetricsTable() (without the timing ones if asked).
std::vector<std::string> MetricsColumns(bool include_timings = true);
/// The columns that measure time (they differ between otherwise identical runs).
std::vector<std::string> TimingColumns();
/// One CSV row for MetricsColumns(include_timings): integers as integers, reals with 17
/// significant digits, NaN as "nan" (pandas and numpy read it as NaN), booleans 0/1.
std::string FormatMetricsRow(const IterationSummary& s, bool include_timings = true);
/// Writes the header and every row to path.tmp, then renames it to path. Throws rkhs::Error
/// naming the path if it cannot be written.
void WriteMetricsCsv(const std::string& path, const std::vector<IterationSummary>& rows,
                     bool include_timings = true);

/// metrics.csv of RKHS-PPO: an rl::CsvCallback over MetricsTable() (or a table extending it).
class CsvLogger final : public rl::CsvCallback<IterationSummary> {
 public:
  /// Opens (truncates) path with MetricsTable()'s columns; throws rkhs::Error naming it if it
  /// cannot be opened.
  explicit CsvLogger(const std::string& path, bool include_timings = true)
      : CsvLogger(path, MetricsTable(), include_timings) {}
  /// The same with another table (MetricsTable() extended by a kind's own columns).
  CsvLogger(const std::string& path, base::ColumnTable<IterationSummary> table,
            bool include_timings = true)
      : rl::CsvCallback<IterationSummary>(path, std::move(table), include_timings) {}
};

}  // namespace rkhs::policy
