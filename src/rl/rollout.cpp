// The rollout collector and the policy helpers.
#include "rkhs/rl/rollout.hpp"

#include <cmath>
#include <limits>

#include "rkhs/base/error.hpp"

namespace rkhs::rl {


Policy SamplingPolicy(ActionProbabilities probs) {
  if (!probs) throw Error("SamplingPolicy: probs is empty");
  return [probs = std::move(probs)](const Eigen::VectorXd& obs, std::mt19937_64& rng) {
    return base::SampleIndex(probs(obs), rng);
  };
}

Policy UniformRandomPolicy(int num_actions) {
  if (num_actions < 1) throw Error(FieldValue("num_actions", num_actions) + ": must be >= 1");
  return [num_actions](const Eigen::VectorXd&, std::mt19937_64& rng) {
    return base::UniformInt(rng, num_actions);
  };
}

double Rollout::MeanEpisodeReturn() const {
  if (episode_returns.empty()) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0.0;
  for (double r : episode_returns) sum += r;
  return sum / static_cast<double>(episode_returns.size());
}

bool RolloutCollector::Options::IsValid(std::string* /*why*/) const { return true; }

RolloutCollector::RolloutCollector(std::unique_ptr<Environment> env, Options options)
    : env_(std::move(env)), options_(options), policy_rng_(base::MakeGenerator(options.seed, 1)) {
  if (!env_) throw Error("RolloutCollector: env is null");
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}

Rollout RolloutCollector::Collect(int num_steps, const Policy& policy,
                                  const ActionProbabilities& probs) {
  if (num_steps < 1) throw Error(FieldValue("num_steps", num_steps) + ": must be >= 1");
  if (!policy) throw Error("RolloutCollector::Collect: policy is empty");
  const EnvSpec& spec = env_->spec();
  const int d = spec.obs_dim;
  const int num_actions = spec.num_actions;

  Rollout out;
  base::Transitions& data = out.data;
  data.num_actions = num_actions;
  data.states.resize(num_steps, d);
  data.actions.resize(num_steps);
  data.rewards.resize(num_steps);
  data.next_states.resize(num_steps, d);
  data.done.resize(num_steps);
  if (options_.record_next_actions) data.next_actions.resize(num_steps);
  if (probs) data.next_action_probs.resize(num_steps, num_actions);
  out.truncated.resize(num_steps);

  auto draw = [&](const Eigen::VectorXd& obs) {
    const int a = policy(obs, policy_rng_);
    if (a < 0 || a >= num_actions) {
      throw Error("policy returned " + FieldValue("action", a) + ": must be in [0, " +
                  std::to_string(num_actions) + ")");
    }
    return a;
  };
  auto start_episode = [&] {
    obs_ = seeded_ ? env_->Reset() : env_->Reset(options_.seed);
    seeded_ = true;
    in_episode_ = true;
    episode_return_ = 0.0;
    episode_length_ = 0;
  };

  if (!options_.continue_episodes) in_episode_ = false;
  if (!in_episode_) start_episode();
  int action = draw(obs_);
  Eigen::VectorXd next_obs(d);
  for (int i = 0; i < num_steps; ++i) {
    const StepOutcome step = env_->StepInto(action, next_obs);
    data.states.row(i) = obs_.transpose();
    data.actions(i) = action;
    data.rewards(i) = step.reward;
    data.next_states.row(i) = next_obs.transpose();
    data.done(i) = step.terminated ? 1.0 : 0.0;
    out.truncated(i) = step.truncated && !step.terminated ? 1 : 0;
    if (probs) {
      const Eigen::VectorXd p = probs(next_obs);
      if (p.size() != num_actions) {
        throw Error("action probabilities have " + std::to_string(p.size()) +
                    " entries: must have num_actions = " + std::to_string(num_actions));
      }
      if (!(p.minCoeff() >= 0.0) || std::abs(p.sum() - 1.0) > 1e-9) {
        throw Error(FieldValue("action probabilities sum", p.sum()) +
                    ": must be non-negative and sum to 1 within 1e-9");
      }
      data.next_action_probs.row(i) = p.transpose();
    }
    int next_action = -1;
    if (options_.record_next_actions) {
      next_action = draw(next_obs);
      data.next_actions(i) = next_action;
    }
    episode_return_ += step.reward;
    ++episode_length_;
    ++total_steps_;
    if (step.terminated || step.truncated) {
      out.episode_returns.push_back(episode_return_);
      out.episode_lengths.push_back(episode_length_);
      ++episodes_finished_;
      start_episode();
      if (i + 1 < num_steps) action = draw(obs_);
    } else {
      obs_ = next_obs;
      if (i + 1 < num_steps) action = next_action >= 0 ? next_action : draw(obs_);
    }
  }
  return out;
}

}  // namespace rkhs::rl
