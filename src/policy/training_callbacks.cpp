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
                                "fit_samples",
                                "q_rkhs_norm",
                                "policy_rkhs_norm_exact",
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
  if (include_timings) os << base::FormatReal(s.wall_seconds) << ',';
  os << base::FormatReal(s.step_size) << ',' << base::FormatReal(s.mean_return) << ','
     << base::FormatReal(s.eval_return) << ',' << base::FormatReal(s.kl) << ','
     << base::FormatReal(s.policy_rkhs_norm) << ',' << s.q_solver_iterations << ','
     << base::FormatReal(s.q_relative_residual) << ',' << (s.q_solver_converged ? 1 : 0) << ','
     << s.episodes_finished << ',' << s.num_centers << ',' << s.samples << ','
     << base::FormatReal(s.mean_reward) << ',' << base::FormatReal(s.policy_entropy) << ','
     << base::FormatReal(s.policy_rkhs_norm_bound) << ','
     << base::FormatReal(s.compression_sup_error) << ',' << s.fit_samples << ','
     << base::FormatReal(s.q_rkhs_norm) << ',' << (s.policy_rkhs_norm_exact ? 1 : 0);
  if (include_timings)
    os << ',' << base::FormatReal(s.q_seconds) << ',' << base::FormatReal(s.rollout_seconds) << ','
       << base::FormatReal(s.eval_seconds);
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

}  // namespace rkhs::policy
