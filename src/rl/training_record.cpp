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

void ReturnTracker::Transfer(base::StateArchive& ar) {
  std::vector<int> iterations;
  std::vector<std::int64_t> steps;
  std::vector<double> means, last(last_returns_.begin(), last_returns_.end());
  for (const Point& p : points_) {
    iterations.push_back(p.iteration);
    steps.push_back(p.env_steps);
    means.push_back(p.mean_return);
  }
  ar.Field("returns.iterations", iterations);
  ar.Field("returns.env_steps", steps);
  ar.Field("returns.means", means);
  ar.Field("returns.last", last);
  ar.Field("returns.first_iteration", first_iteration_);
  ar.Field("returns.first_steps", first_steps_);
  ar.Field("returns.episodes_finished", episodes_finished_);
  if (ar.saving()) return;
  if (steps.size() != iterations.size() || means.size() != iterations.size())
    throw Error(ar.source() + ": the return tracker's lists differ in length");
  points_.clear();
  for (std::size_t i = 0; i < iterations.size(); ++i)
    points_.push_back({iterations[i], steps[i], means[i]});
  last_returns_.assign(last.begin(), last.end());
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

std::optional<int> ReturnTracker::batch_stays_from_iteration() const {
  const auto from = StaysFrom();
  if (!from) return std::nullopt;
  return points_[*from].iteration;
}

std::optional<std::int64_t> ReturnTracker::steps_batch_stays() const {
  const auto from = StaysFrom();
  if (!from) return std::nullopt;
  return points_[*from].env_steps;
}

double ReturnTracker::final_mean_return() const {
  if (last_returns_.empty()) return std::numeric_limits<double>::quiet_NaN();
  return std::accumulate(last_returns_.begin(), last_returns_.end(), 0.0) /
         static_cast<double>(last_returns_.size());
}

void TrainingSummary::RecordReturns(const ReturnTracker& returns) {
  iteration_to_threshold = returns.iteration_to_threshold();
  steps_to_threshold = returns.steps_to_threshold();
  batch_stays_from_iteration = returns.batch_stays_from_iteration();
  steps_batch_stays = returns.steps_batch_stays();
  final_mean_return = returns.final_mean_return();
  episodes_finished = returns.episodes_finished();
}

std::vector<std::pair<std::string, SummaryValue>> TrainingSummaryFields(const TrainingSummary& s,
                                                                        std::size_t iterations) {
  auto real = [](double v) -> SummaryValue {
    if (!std::isfinite(v)) return std::monostate{};
    return v;
  };
  auto opt_real = [&](const std::optional<double>& v) -> SummaryValue {
    return v ? real(*v) : SummaryValue{};
  };
  auto opt_int = [](const auto& v) -> SummaryValue {
    if (!v) return std::monostate{};
    return static_cast<std::int64_t>(*v);
  };
  return {
      {"training_status", std::string(base::EnumName(s.status))},
      {"training_message", s.message},
      {"iterations", static_cast<std::int64_t>(iterations)},
      {"env_steps", s.env_steps},
      {"train_seconds", s.wall_seconds},
      {"eval_seconds", s.eval_seconds},
      {"steps_per_second",
       s.wall_seconds > 0.0 ? static_cast<double>(s.env_steps) / s.wall_seconds : 0.0},
      {"threshold", real(s.threshold)},
      {"iteration_to_threshold", opt_int(s.iteration_to_threshold)},
      {"steps_to_threshold", opt_int(s.steps_to_threshold)},
      {"wall_seconds_to_threshold", opt_real(s.wall_seconds_to_threshold)},
      {"batch_stays_from_iteration", opt_int(s.batch_stays_from_iteration)},
      {"steps_batch_stays", opt_int(s.steps_batch_stays)},
      {"wall_seconds_batch_stays", opt_real(s.wall_seconds_batch_stays)},
      {"eval_episodes", static_cast<std::int64_t>(s.eval_episodes)},
      {"evaluations", s.evaluations},
      {"iteration_solved", opt_int(s.iteration_solved)},
      {"steps_to_solved", opt_int(s.steps_to_solved)},
      {"wall_seconds_to_solved", opt_real(s.wall_seconds_to_solved)},
      {"stays_solved", s.stays_solved ? SummaryValue{*s.stays_solved} : SummaryValue{}},
      {"final_mean_return", real(s.final_mean_return)},
      {"final_eval_return", real(s.final_eval_return)},
      {"final_eval_greedy_return", real(s.final_eval_greedy_return)},
      {"episodes_finished", s.episodes_finished},
  };
}

}  // namespace rkhs::rl
