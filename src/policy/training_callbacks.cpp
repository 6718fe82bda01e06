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
  ar.Field("record.step_size", r.step_size);
  ar.Field("record.kl", r.kl);
  ar.Field("record.policy_rkhs_norm", r.policy_rkhs_norm);
  ar.Field("record.q_solver_iterations", r.q_solver_iterations);
  ar.Field("record.q_relative_residual", r.q_relative_residual);
  ar.Field("record.q_solver_converged", r.q_solver_converged);
  ar.Field("record.episodes_finished", r.episodes_finished);
  ar.Field("record.num_centers", r.num_centers);
  ar.Field("record.samples", r.samples);
  ar.Field("record.mean_reward", r.mean_reward);
  ar.Field("record.policy_entropy", r.policy_entropy);
  ar.Field("record.policy_rkhs_norm_bound", r.policy_rkhs_norm_bound);
  ar.Field("record.compression_sup_error", r.compression_sup_error);
  ar.Field("record.fit_samples", r.fit_samples);
  ar.Field("record.q_rkhs_norm", r.q_rkhs_norm);
  ar.Field("record.policy_rkhs_norm_exact", r.policy_rkhs_norm_exact);
  ar.Field("record.q_seconds", r.q_seconds);
  ar.Field("record.rollout_seconds", r.rollout_seconds);
  ar.Field("record.eval_seconds", r.eval_seconds);
  ar.Field("record.train_seconds", r.train_seconds);
  ar.Field("record.q_check_bias", r.q_check_bias);
  ar.Field("record.q_check_advantage_rmse", r.q_check_advantage_rmse);
  ar.Field("record.q_check_advantage_scale", r.q_check_advantage_scale);
  ar.Field("record.q_check_stderror", r.q_check_stderror);
  ar.Field("record.span_miss_fraction", r.span_miss_fraction);
  ar.Field("record.span_residual_mean", r.span_residual_mean);
  ar.Field("record.atoms_replaced", r.atoms_replaced);
  ar.Field("record.replacement_kl", r.replacement_kl);
  ar.Field("record.action_counts", r.action_counts);
}

}  // namespace rkhs::policy
