// rkhs/envs/limits.hpp — the largest values the environments' integer options accept (the
// bounds their option schemas state): generous for research use, small enough that a typo
// (substeps = 1000000000) is refused instead of running for days.
#pragma once

namespace rkhs::envs::limits {

inline constexpr int kSubsteps = 10'000;          ///< integration sub-steps per decision step
inline constexpr int kSolverIterations = 1'000;   ///< Box2D solver iterations per world step
inline constexpr int kEpisodeSteps = 10'000'000;  ///< a TimeLimit's length
inline constexpr int kArms = 65'536;              ///< bandit arms

}  // namespace rkhs::envs::limits
