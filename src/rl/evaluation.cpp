#include "rkhs/rl/evaluation.hpp"

#include <cmath>
#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::rl {

bool EvaluationOptions::IsValid(std::string* why) const {
  if (episodes < 1)
    return base::Fail(why, FieldValue("eval.episodes", episodes) + ": must be >= 1");
  if (first_episode < 0)
    return base::Fail(why, FieldValue("first_episode", first_episode) + ": must be >= 0");
  if (max_episode_steps < 1)
    return base::Fail(why,
                      FieldValue("eval.max_episode_steps", max_episode_steps) + ": must be >= 1");
  return true;
}

EvaluationResult MonteCarloEvaluate(const StochasticPolicy& policy, const Environment& environment,
                                    const EvaluationOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw Error(why);
  const EnvSpec& spec = environment.spec();
  if (spec.num_actions != policy.num_actions())
    throw Error("evaluate: the policy has " + std::to_string(policy.num_actions()) +
                " actions, environment '" + spec.name + "' " + std::to_string(spec.num_actions));
  const bool has_limit = spec.max_episode_steps > 0;
  Eigen::VectorXd next(spec.obs_dim), probs(spec.num_actions);
  EvaluationResult result;
  double total = 0.0;
  for (int j = 0; j < options.episodes; ++j) {
    const auto index =
        static_cast<std::uint64_t>(options.first_episode) + static_cast<std::uint64_t>(j);
    auto env = environment.Clone();
    Eigen::VectorXd obs =
        env->Reset(base::StreamSeed(options.seed, base::Stream::kEvalEpisodes, index));
    std::mt19937_64 rng(base::StreamSeed(options.seed, base::Stream::kEvalPolicy, index));
    double ret = 0.0;
    int t = 0;
    for (;;) {
      int a;
      if (options.greedy) {
        a = policy.GreedyAction(obs);
      } else {
        policy.ProbabilitiesAt(obs, probs);
        a = base::SampleIndex(probs, rng);
      }
      const StepOutcome out = env->StepInto(a, next);
      ret += out.reward;
      ++t;
      if (out.terminated || out.truncated || (!has_limit && t >= options.max_episode_steps)) break;
      obs.swap(next);
    }
    result.returns.push_back(ret);
    result.lengths.push_back(t);
    total += ret;
  }
  result.mean_return = total / options.episodes;
  return result;
}

MonteCarloQResult MonteCarloQ(const StochasticPolicy& policy, const Environment& environment,
                              const Eigen::Ref<const Eigen::VectorXd>& state,
                              const MonteCarloQOptions& o) {
  if (o.rollouts < 1 || !(o.gamma >= 0.0 && o.gamma < 1.0) || o.horizon < 1)
    throw Error("Monte-Carlo Q: rollouts = " + std::to_string(o.rollouts) +
                ", gamma = " + std::to_string(o.gamma) +
                ", horizon = " + std::to_string(o.horizon) + " (need >= 1, in [0, 1), >= 1)");
  const EnvSpec& spec = environment.spec();
  const int A = spec.num_actions;
  if (A != policy.num_actions())
    throw Error("Monte-Carlo Q: the policy has " + std::to_string(policy.num_actions()) +
                " actions, environment '" + spec.name + "' " + std::to_string(A));
  Eigen::MatrixXd returns(A, o.rollouts);
  Eigen::VectorXd next(spec.obs_dim), probs(A);
  for (int a = 0; a < A; ++a)
    for (int j = 0; j < o.rollouts; ++j) {
      const auto index = static_cast<std::uint64_t>(j);
      auto env = environment.Clone();
      env->Reset(base::StreamSeed(o.seed, base::Stream::kEvalEpisodes, index));
      env->SetState(state);
      std::mt19937_64 rng(base::StreamSeed(o.seed, base::Stream::kEvalPolicy, index));
      double ret = 0.0, discount = 1.0;
      int action = a;
      for (int t = 0; t < o.horizon; ++t) {
        const StepOutcome out = env->StepInto(action, next);
        ret += discount * out.reward;
        discount *= o.gamma;
        if (out.terminated || out.truncated) break;
        policy.ProbabilitiesAt(next, probs);
        action = base::SampleIndex(probs, rng);
      }
      returns(a, j) = ret;
    }
  MonteCarloQResult r;
  r.q = returns.rowwise().mean();
  r.stderror.resize(A);
  for (int a = 0; a < A; ++a) {
    const double var = o.rollouts > 1 ? (returns.row(a).array() - r.q[a]).square().sum() /
                                            static_cast<double>(o.rollouts - 1)
                                      : 0.0;
    r.stderror[a] = std::sqrt(var / static_cast<double>(o.rollouts));
  }
  return r;
}

}  // namespace rkhs::rl
