#include "rkhs/rl/callbacks.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::rl {

EarlyStopRule::EarlyStopRule(double threshold, int patience, bool use_eval)
    : threshold_(threshold), patience_(patience), use_eval_(use_eval) {
  if (!std::isfinite(threshold))
    throw Error(FieldValue("early_stop.threshold", threshold) + ": must be finite");
  if (patience < 1) throw Error(FieldValue("early_stop.patience", patience) + ": must be >= 1");
}

bool EarlyStopRule::Update(const TrainingRecord& record) {
  const double v = use_eval_ ? record.eval_return : record.mean_return;
  if (std::isnan(v)) return false;
  run_ = v >= threshold_ ? run_ + 1 : 0;
  if (run_ >= patience_) {
    stopped_at_ = record.iteration;
    return true;
  }
  return false;
}

std::string EarlyStopRule::Reason() const {
  return std::string(use_eval_ ? "eval_return" : "mean_return") +
         " >= " + base::FormatReal(threshold_) + " for " + std::to_string(patience_) +
         " iterations (at iteration " + std::to_string(stopped_at_) + ")";
}

WallTimeRule::WallTimeRule(double seconds) : seconds_(seconds) {
  if (!(seconds > 0.0) || !std::isfinite(seconds))
    throw Error(FieldValue("time_limit_seconds", seconds) + ": must be a finite number > 0");
}

bool WallTimeRule::Update(const TrainingRecord& record) {
  if (record.wall_seconds >= seconds_) {
    at_ = record.wall_seconds;
    return true;
  }
  return false;
}

std::string WallTimeRule::Reason() const {
  return "wall-time limit " + base::FormatReal(seconds_) + " s reached (" + base::FormatReal(at_) +
         " s)";
}

}  // namespace rkhs::rl

namespace rkhs::rl {
void TransferRecord(base::StateArchive& ar, TrainingRecord& r) {
  RKHS_ARCHIVE_MEMBERS(ar, "record.", r, iteration, env_steps, wall_seconds, mean_return,
                       eval_return, eval_greedy_return);
}
}  // namespace rkhs::rl
