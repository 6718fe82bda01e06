// rkhs/irl/demonstrations.hpp — expert demonstrations for continuous IRL: N whole episodes of a
// policy recorded as transitions (the data of `rkhs irl demos`, docs/interfaces.md's transitions
// CSV).
#pragma once

#include <cstdint>
#include <vector>

#include "rkhs/base/transitions.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::irl {

struct Demonstrations {
  base::Transitions data;               ///< the episodes' transitions, in order
  std::vector<double> episode_returns;  ///< undiscounted environment returns
  std::vector<int> episode_lengths;     ///< transitions per episode (sum = data.size())
  double MeanReturn() const;
};

/// Runs `episodes` >= 1 whole episodes of `policy` on a clone of `environment` through
/// rl::RolloutCollector (seeded by StreamSeed(seed, kExpertDemos, 0); actions sampled, or the
/// policy's own draws) and returns them cut at the end of the last one. Episodes of an
/// environment without a time limit are cut at max_episode_steps (recorded with done = 0).
/// Throws rkhs::Error if episodes < 1.
Demonstrations RecordEpisodes(const rl::StochasticPolicy& policy,
                              const rl::Environment& environment, int episodes, std::uint64_t seed,
                              int max_episode_steps = 100000);

/// The first `episodes` episodes of a demonstration set (all if fewer or episodes <= 0).
Demonstrations FirstEpisodes(const Demonstrations& demos, int episodes);

/// Concatenates transition sets of one state dimension and action count (optional columns kept
/// only if every set has them).
base::Transitions ConcatenateTransitions(const std::vector<base::Transitions>& parts);

}  // namespace rkhs::irl
