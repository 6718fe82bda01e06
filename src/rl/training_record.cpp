#include "rkhs/rl/training_record.hpp"

#include <cmath>
#include <numeric>

#include "rkhs/base/error.hpp"

namespace rkhs::rl {

ReturnTracker::ReturnTracker(double threshold, int final_window)
    : threshold_(threshold), final_window_(static_cast<std::size_t>(final_window)) {
  if (final_window < 1) throw Error(FieldValue("final_window", final_window) + ": must be >= 1");
  if (std::isinf(threshold))
    throw Error(FieldValue("threshold", threshold) + ": must be finite or nan");
}

double ReturnTracker::AddIteration(int iteration, std::int64_t env_steps,
                                   const std::vector<double>& episode_returns) {
  double mean = std::numeric_limits<double>::quiet_NaN();
  if (!episode_returns.empty())
    mean = std::accumulate(episode_returns.begin(), episode_returns.end(), 0.0) /
           static_cast<double>(episode_returns.size());
  for (double r : episode_returns) {
    last_returns_.push_back(r);
    if (last_returns_.size() > final_window_) last_returns_.pop_front();
  }
  episodes_finished_ += static_cast<std::int64_t>(episode_returns.size());
  points_.push_back({iteration, env_steps, mean});
  if (!std::isnan(threshold_) && !first_iteration_ && !std::isnan(mean) && mean >= threshold_) {
    first_iteration_ = iteration;
    first_steps_ = env_steps;
  }
  return mean;
}

std::optional<std::size_t> ReturnTracker::StaysFrom() const {
  if (std::isnan(threshold_)) return std::nullopt;
  std::optional<std::size_t> from;
  for (std::size_t i = points_.size(); i-- > 0;) {
    const double r = points_[i].mean_return;
    if (std::isnan(r)) continue;
    if (r >= threshold_)
      from = i;
    else
      break;
  }
  return from;
}

std::optional<int> ReturnTracker::stays_solved_from_iteration() const {
  const auto from = StaysFrom();
  if (!from) return std::nullopt;
  return points_[*from].iteration;
}

std::optional<std::int64_t> ReturnTracker::steps_stays_solved() const {
  const auto from = StaysFrom();
  if (!from) return std::nullopt;
  return points_[*from].env_steps;
}

double ReturnTracker::final_mean_return() const {
  if (last_returns_.empty()) return std::numeric_limits<double>::quiet_NaN();
  return std::accumulate(last_returns_.begin(), last_returns_.end(), 0.0) /
         static_cast<double>(last_returns_.size());
}

}  // namespace rkhs::rl
