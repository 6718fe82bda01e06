#include "rkhs/rl/evaluation.hpp"

#include <random>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"

namespace rkhs::rl {

bool EvaluationOptions::IsValid(std::string* why) const {
  if (episodes < 1)
    return base::Fail(why, FieldValue("eval.episodes", episodes) + ": must be >= 1");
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
    const auto index = static_cast<std::uint64_t>(j);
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

}  // namespace rkhs::rl
