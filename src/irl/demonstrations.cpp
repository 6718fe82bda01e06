// Expert demonstrations: whole episodes of a policy through the one rollout collector.
#include "rkhs/irl/demonstrations.hpp"

#include <numeric>
#include <string>

#include "rkhs/base/error.hpp"
#include "rkhs/base/random.hpp"
#include "rkhs/irl/continuous_irl.hpp"
#include "rkhs/rl/rollout.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::irl {

double Demonstrations::MeanReturn() const {
  if (episode_returns.empty()) return std::numeric_limits<double>::quiet_NaN();
  return std::accumulate(episode_returns.begin(), episode_returns.end(), 0.0) /
         static_cast<double>(episode_returns.size());
}

base::Transitions ConcatenateTransitions(const std::vector<base::Transitions>& parts) {
  if (parts.empty()) throw Error("ConcatenateTransitions: no parts");
  Eigen::Index n = 0;
  bool next_actions = true, probs = true;
  for (const auto& p : parts) {
    if (p.dim() != parts[0].dim() || p.num_actions != parts[0].num_actions)
      throw Error("ConcatenateTransitions: parts of different dimension or action count");
    n += p.size();
    next_actions = next_actions && p.has_next_actions();
    probs = probs && p.has_next_action_probs();
  }
  base::Transitions out;
  out.Resize(n, parts[0].dim(), parts[0].num_actions);
  if (next_actions) out.next_actions.resize(n);
  if (probs) out.next_action_probs.resize(n, out.num_actions);
  Eigen::Index at = 0;
  for (const auto& p : parts) {
    const Eigen::Index m = p.size();
    out.states.middleRows(at, m) = p.states;
    out.next_states.middleRows(at, m) = p.next_states;
    out.actions.segment(at, m) = p.actions;
    out.rewards.segment(at, m) = p.rewards;
    out.done.segment(at, m) = p.done;
    if (next_actions) out.next_actions.segment(at, m) = p.next_actions;
    if (probs) out.next_action_probs.middleRows(at, m) = p.next_action_probs;
    at += m;
  }
  return out;
}

Demonstrations RecordEpisodes(const rl::StochasticPolicy& policy,
                              const rl::Environment& environment, int episodes, std::uint64_t seed,
                              int max_episode_steps) {
  if (episodes < 1) throw Error("demos: episodes = " + std::to_string(episodes) + ": must be >= 1");
  std::unique_ptr<rl::Environment> env = environment.Clone();
  if (env->spec().max_episode_steps == 0)
    env = std::make_unique<rl::TimeLimit>(std::move(env), max_episode_steps);
  rl::RolloutCollector::Options ro;
  ro.seed = base::StreamSeed(seed, base::Stream::kExpertDemos, 0);
  ro.continue_episodes = true;
  rl::RolloutCollector collector(std::move(env), ro);
  Demonstrations out;
  std::vector<base::Transitions> parts;
  int length = 0;
  while (static_cast<int>(out.episode_returns.size()) < episodes) {
    rl::Rollout b = collector.Collect(1000, policy);
    Eigen::Index keep = b.data.size();
    std::size_t r = 0;
    for (Eigen::Index i = 0; i < b.data.size(); ++i) {
      ++length;
      if (b.data.done(i) > 0.5 || b.truncated(i) != 0) {
        out.episode_lengths.push_back(length);
        out.episode_returns.push_back(b.episode_returns.at(r++));
        length = 0;
        if (static_cast<int>(out.episode_returns.size()) == episodes) {
          keep = i + 1;
          break;
        }
      }
    }
    parts.push_back(SelectTransitions(b.data, [&] {
      std::vector<Eigen::Index> idx(static_cast<std::size_t>(keep));
      std::iota(idx.begin(), idx.end(), Eigen::Index{0});
      return idx;
    }()));
  }
  out.data = ConcatenateTransitions(parts);
  return out;
}

Demonstrations FirstEpisodes(const Demonstrations& demos, int episodes) {
  const int total = static_cast<int>(demos.episode_lengths.size());
  if (episodes <= 0 || episodes >= total) return demos;
  Demonstrations out;
  Eigen::Index n = 0;
  for (int e = 0; e < episodes; ++e) {
    n += demos.episode_lengths[static_cast<std::size_t>(e)];
    out.episode_lengths.push_back(demos.episode_lengths[static_cast<std::size_t>(e)]);
    out.episode_returns.push_back(demos.episode_returns[static_cast<std::size_t>(e)]);
  }
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(n));
  std::iota(idx.begin(), idx.end(), Eigen::Index{0});
  out.data = SelectTransitions(demos.data, idx);
  return out;
}

}  // namespace rkhs::irl
