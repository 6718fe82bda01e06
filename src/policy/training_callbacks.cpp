#include "rkhs/policy/training_callbacks.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"

namespace rkhs::policy {
namespace {

std::string Real(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

}  // namespace

std::vector<std::string> MetricsColumns(bool include_timings) {
  std::vector<std::string> c = {"iteration",
                                "env_steps",
                                "wall_seconds",
                                "step_size",
                                "mean_return",
                                "eval_return",
                                "kl",
                                "policy_rkhs_norm",
                                "q_solver_iterations",
                                "q_relative_residual",
                                "q_solver_converged",
                                "episodes_finished",
                                "num_centers",
                                "samples",
                                "mean_reward",
                                "policy_entropy",
                                "policy_rkhs_norm_bound",
                                "compression_sup_error",
                                "q_seconds",
                                "rollout_seconds",
                                "eval_seconds"};
  if (!include_timings) {
    std::vector<std::string> kept;
    const auto timing = TimingColumns();
    for (auto& name : c)
      if (std::find(timing.begin(), timing.end(), name) == timing.end()) kept.push_back(name);
    return kept;
  }
  return c;
}

std::vector<std::string> TimingColumns() {
  return {"wall_seconds", "q_seconds", "rollout_seconds", "eval_seconds"};
}

std::string FormatMetricsRow(const IterationSummary& s, bool include_timings) {
  std::ostringstream os;
  os << s.iteration << ',' << s.env_steps << ',';
  if (include_timings) os << Real(s.wall_seconds) << ',';
  os << Real(s.step_size) << ',' << Real(s.mean_return) << ',' << Real(s.eval_return) << ','
     << Real(s.kl) << ',' << Real(s.policy_rkhs_norm) << ',' << s.q_solver_iterations << ','
     << Real(s.q_relative_residual) << ',' << (s.q_solver_converged ? 1 : 0) << ','
     << s.episodes_finished << ',' << s.num_centers << ',' << s.samples << ','
     << Real(s.mean_reward) << ',' << Real(s.policy_entropy) << ','
     << Real(s.policy_rkhs_norm_bound) << ',' << Real(s.compression_sup_error);
  if (include_timings)
    os << ',' << Real(s.q_seconds) << ',' << Real(s.rollout_seconds) << ',' << Real(s.eval_seconds);
  return os.str();
}

namespace {
std::string Header(bool include_timings) {
  std::string h;
  for (const auto& c : MetricsColumns(include_timings)) h += (h.empty() ? "" : ",") + c;
  return h;
}
}  // namespace

void WriteMetricsCsv(const std::string& path, const std::vector<IterationSummary>& rows,
                     bool include_timings) {
  base::WriteFileAtomically(
      path,
      [&](std::ostream& out) {
        out << Header(include_timings) << '\n';
        for (const auto& r : rows) out << FormatMetricsRow(r, include_timings) << '\n';
      },
      "metrics csv");
}

CsvLogger::CsvLogger(const std::string& path, bool include_timings)
    : out_(path), path_(path), include_timings_(include_timings) {
  if (!out_) throw Error("csv logger: cannot open '" + path + "' for writing");
  out_ << Header(include_timings_) << '\n';
  out_.flush();
}

CallbackAction CsvLogger::OnIteration(const IterationSummary& summary) {
  out_ << FormatMetricsRow(summary, include_timings_) << '\n';
  out_.flush();
  return CallbackAction::kContinue;
}

EarlyStopOnReturn::EarlyStopOnReturn(double threshold, int patience, bool use_eval)
    : threshold_(threshold), patience_(patience), use_eval_(use_eval) {
  if (!std::isfinite(threshold))
    throw Error(FieldValue("early_stop.threshold", threshold) + ": must be finite");
  if (patience < 1) throw Error(FieldValue("early_stop.patience", patience) + ": must be >= 1");
}

CallbackAction EarlyStopOnReturn::OnIteration(const IterationSummary& summary) {
  const double v = use_eval_ ? summary.eval_return : summary.mean_return;
  if (std::isnan(v)) return CallbackAction::kContinue;
  run_ = v >= threshold_ ? run_ + 1 : 0;
  if (run_ >= patience_) {
    stopped_at_ = summary.iteration;
    return CallbackAction::kStop;
  }
  return CallbackAction::kContinue;
}

std::string EarlyStopOnReturn::StopReason() const {
  return std::string(use_eval_ ? "eval_return" : "mean_return") + " >= " + Real(threshold_) +
         " for " + std::to_string(patience_) + " iterations (at iteration " +
         std::to_string(stopped_at_) + ")";
}

WallTimeLimit::WallTimeLimit(double seconds) : seconds_(seconds) {
  if (!(seconds > 0.0) || !std::isfinite(seconds))
    throw Error(FieldValue("time_limit_seconds", seconds) + ": must be a finite number > 0");
}

CallbackAction WallTimeLimit::OnIteration(const IterationSummary& summary) {
  if (summary.wall_seconds >= seconds_) {
    at_ = summary.wall_seconds;
    return CallbackAction::kStop;
  }
  return CallbackAction::kContinue;
}

std::string WallTimeLimit::StopReason() const {
  return "wall-time limit " + Real(seconds_) + " s reached (" + Real(at_) + " s)";
}

}  // namespace rkhs::policy
