#include "rkhs/policy/training_callbacks.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::policy {

namespace {
// A column whose value is the member `m` of the record.
#define RKHS_METRIC(m, integer, timing)                                                           \
  base::Column<IterationSummary> {                                                                \
#m, integer, timing, [](const IterationSummary& s) { return static_cast<double>(s.m); },      \
                                                                                          nullptr \
  }
}  // namespace

const base::ColumnTable<IterationSummary>& MetricsTable() {
  static const base::ColumnTable<IterationSummary> table({
      RKHS_METRIC(iteration, true, false),
      RKHS_METRIC(env_steps, true, false),
      RKHS_METRIC(wall_seconds, false, true),
      RKHS_METRIC(step_size, false, false),
      RKHS_METRIC(mean_return, false, false),
      RKHS_METRIC(eval_return, false, false),
      RKHS_METRIC(kl, false, false),
      RKHS_METRIC(policy_rkhs_norm, false, false),
      RKHS_METRIC(q_solver_iterations, true, false),
      RKHS_METRIC(q_relative_residual, false, false),
      RKHS_METRIC(q_solver_converged, true, false),
      RKHS_METRIC(episodes_finished, true, false),
      RKHS_METRIC(num_centers, true, false),
      RKHS_METRIC(samples, true, false),
      RKHS_METRIC(mean_reward, false, false),
      RKHS_METRIC(policy_entropy, false, false),
      RKHS_METRIC(policy_rkhs_norm_bound, false, false),
      RKHS_METRIC(compression_sup_error, false, false),
      RKHS_METRIC(fit_samples, true, false),
      RKHS_METRIC(q_rkhs_norm, false, false),
      RKHS_METRIC(policy_rkhs_norm_exact, true, false),
      RKHS_METRIC(eval_greedy_return, false, false),
      RKHS_METRIC(q_seconds, false, true),
      RKHS_METRIC(rollout_seconds, false, true),
      RKHS_METRIC(eval_seconds, false, true),
      RKHS_METRIC(q_check_bias, false, false),
      RKHS_METRIC(q_check_advantage_rmse, false, false),
      RKHS_METRIC(q_check_advantage_scale, false, false),
      RKHS_METRIC(q_check_stderror, false, false),
      RKHS_METRIC(train_seconds, false, true),
      RKHS_METRIC(span_miss_fraction, false, false),
      RKHS_METRIC(span_residual_mean, false, false),
      RKHS_METRIC(atoms_replaced, true, false),
      RKHS_METRIC(replacement_kl, false, false),
  });
  return table;
}
#undef RKHS_METRIC

std::vector<std::string> MetricsColumns(bool include_timings) {
  return MetricsTable().Names(include_timings);
}

std::vector<std::string> TimingColumns() { return MetricsTable().TimingNames(); }

std::string FormatMetricsRow(const IterationSummary& s, bool include_timings) {
  return MetricsTable().Row(s, include_timings);
}

void WriteMetricsCsv(const std::string& path, const std::vector<IterationSummary>& rows,
                     bool include_timings) {
  base::WriteRecordsCsv(path, MetricsTable(), rows, include_timings);
}

void TransferRecord(base::StateArchive& ar, IterationSummary& r) {
  rl::TransferRecord(ar, r);
  RKHS_ARCHIVE_MEMBERS(
      ar, "record.", r, step_size, kl, policy_rkhs_norm, q_solver_iterations, q_relative_residual,
      q_solver_converged, episodes_finished, num_centers, samples, mean_reward, policy_entropy,
      policy_rkhs_norm_bound, compression_sup_error, fit_samples, q_rkhs_norm,
      policy_rkhs_norm_exact, q_seconds, rollout_seconds, eval_seconds, train_seconds, q_check_bias,
      q_check_advantage_rmse, q_check_advantage_scale, q_check_stderror, span_miss_fraction,
      span_residual_mean, atoms_replaced, replacement_kl, action_counts);
}

}  // namespace rkhs::policy
