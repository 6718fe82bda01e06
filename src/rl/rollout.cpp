// The rollout collector.
#include "rkhs/rl/rollout.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::rl {

double Rollout::MeanEpisodeReturn() const {
  if (episode_returns.empty()) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0.0;
  for (double r : episode_returns) sum += r;
  return sum / static_cast<double>(episode_returns.size());
}

bool RolloutCollector::Options::IsValid(std::string* /*why*/) const { return true; }

RolloutCollector::RolloutCollector(std::unique_ptr<Environment> env, Options options)
    : env_(std::move(env)),
      options_(options),
      policy_rng_(base::StreamSeed(options.seed, base::Stream::kPolicySampling, 0)) {
  if (!env_) throw Error("RolloutCollector: env is null");
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}

Rollout RolloutCollector::Collect(int num_steps, const StochasticPolicy& policy) {
  if (num_steps < 1) throw Error(FieldValue("num_steps", num_steps) + ": must be >= 1");
  const EnvSpec& spec = env_->spec();
  const int d = spec.obs_dim;
  const int A = spec.num_actions;
  if (policy.num_actions() != A) {
    throw Error("rollout: the policy has " + std::to_string(policy.num_actions()) +
                " actions, environment '" + spec.name + "' " + std::to_string(A));
  }
  const Options& o = options_;
  Rollout out;
  base::Transitions& data = out.data;
  data.Resize(num_steps, d, A);
  if (o.record_next_actions) data.next_actions.resize(num_steps);
  if (o.record_next_action_probs) data.next_action_probs.resize(num_steps, A);
  if (o.record_logits) out.logits.resize(num_steps, A);
  out.truncated.resize(num_steps);
  out.action_counts.assign(static_cast<std::size_t>(A), 0);

  // cur_logits holds f at obs_ and `pending` the action drawn from it (valid while have_cur).
  Eigen::VectorXd cur_logits(A), next_logits(A), probs(A), next_obs(d);
  bool have_cur = false;
  int pending = -1;
  if (!o.continue_episodes) in_episode_ = false;
  for (int i = 0; i < num_steps; ++i) {
    if (!in_episode_) {
      obs_ = env_->Reset(base::StreamSeed(o.seed, base::Stream::kEpisodes,
                                          static_cast<std::uint64_t>(episodes_started_++)));
      in_episode_ = true;
      episode_return_ = 0.0;
      episode_length_ = 0;
      episode_actions_.clear();
      have_cur = false;
    }
    if (!have_cur) {
      policy.DistributionAt(obs_, cur_logits, probs);
      pending = base::SampleIndex(probs, policy_rng_);
    }
    const int a = pending;
    data.states.row(i) = obs_.transpose();
    data.actions[i] = a;
    if (o.record_logits) out.logits.row(i) = cur_logits.transpose();
    ++out.action_counts[static_cast<std::size_t>(a)];
    episode_actions_.push_back(a);
    const StepOutcome step = env_->StepInto(a, next_obs);
    data.rewards[i] = step.reward;
    data.next_states.row(i) = next_obs.transpose();
    data.done[i] = step.terminated ? 1.0 : 0.0;
    out.truncated[i] = step.truncated && !step.terminated ? 1 : 0;
    const bool ends = step.terminated || step.truncated;
    // pi(. | s'_i) and a'_i ~ pi(. | s'_i): one policy evaluation and one draw, reused as the
    // next step's action when the episode goes on within this call. Nothing is evaluated or
    // drawn that is neither recorded nor taken, so that without recording, k calls of n steps
    // draw exactly what one call of k n steps draws.
    const bool taken = !ends && i + 1 < num_steps;
    int next_action = -1;
    if (o.record_next_actions || o.record_next_action_probs || taken) {
      policy.DistributionAt(next_obs, next_logits, probs);
      if (o.record_next_action_probs) data.next_action_probs.row(i) = probs.transpose();
      if (o.record_next_actions || taken) next_action = base::SampleIndex(probs, policy_rng_);
      if (o.record_next_actions) data.next_actions[i] = next_action;
    }
    episode_return_ += step.reward;
    ++episode_length_;
    ++total_steps_;
    if (ends) {
      out.episode_returns.push_back(episode_return_);
      out.episode_lengths.push_back(episode_length_);
      ++episodes_finished_;
      in_episode_ = false;
      episode_actions_.clear();
      have_cur = false;
    } else {
      obs_ = next_obs;
      cur_logits.swap(next_logits);
      pending = next_action;
      have_cur = taken;
    }
  }
  return out;
}

void RolloutCollector::Transfer(base::StateArchive& ar) {
  ar.Field("collector.policy_rng", policy_rng_);
  ar.Field("collector.in_episode", in_episode_);
  ar.Field("collector.episode_return", episode_return_);
  ar.Field("collector.episode_length", episode_length_);
  ar.Field("collector.episode_actions", episode_actions_);
  ar.Field("collector.total_steps", total_steps_);
  ar.Field("collector.episodes_started", episodes_started_);
  ar.Field("collector.episodes_finished", episodes_finished_);
  Eigen::VectorXd obs = in_episode_ ? obs_ : Eigen::VectorXd();
  ar.Field("collector.obs", obs);
  if (ar.saving() || !in_episode_) return;
  // The environment's state: the episode replayed from its reset seed.
  if (episodes_started_ < 1 || static_cast<int>(episode_actions_.size()) != episode_length_)
    throw Error(ar.source() + ": the episode in progress is inconsistent (" +
                std::to_string(episode_actions_.size()) + " actions, length " +
                std::to_string(episode_length_) + ")");
  obs_ = env_->Reset(base::StreamSeed(options_.seed, base::Stream::kEpisodes,
                                      static_cast<std::uint64_t>(episodes_started_ - 1)));
  Eigen::VectorXd next(obs_.size());
  for (const int a : episode_actions_) {
    const StepOutcome step = env_->StepInto(a, next);
    if (step.terminated || step.truncated)
      throw Error(ar.source() +
                  ": replaying the episode in progress ended it early (environment '" +
                  env_->spec().name + "' is not the one the checkpoint was written with)");
    obs_.swap(next);
  }
  const bool same = obs_.size() == obs.size() &&
                    std::memcmp(obs_.data(), obs.data(), sizeof(double) * obs.size()) == 0;
  if (!same)
    throw Error(ar.source() + ": replaying the episode in progress on environment '" +
                env_->spec().name + "' did not reach the saved observation");
}

}  // namespace rkhs::rl
