// testing/transitions.hpp — Transitions of one-dimensional states (tabular problems whose state
// is the cell index), sized for a test to fill in; and the synthetic 4-D sample set of the
// continuous-IRL tests.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <random>

#include "rkhs/base/transitions.hpp"

namespace rkhs::testing {

/// `t` with `num_actions` actions and room for n transitions of 1-D states with the expected
/// form's pi(. | s') columns: states, next_states, actions, rewards, done and next_action_probs
/// resized (their values unset; next_actions left as they are).
inline void ResizeScalarTransitions(base::Transitions& t, Eigen::Index n, int num_actions) {
  t.Resize(n, 1, num_actions);
  t.next_action_probs.resize(n, num_actions);
}

/// n transitions of a 4-D state with 2 actions: s ~ N(0, I) (its first coordinate shifted by
/// `shift`), a = [s_0 + 0.5 noise > 0], s' = s + 0.1 noise, about 5% terminal, rewards 1 (the
/// continuous-IRL tests' expert and agent samples).
inline base::Transitions SyntheticIrlTransitions(Eigen::Index n, std::uint64_t seed,
                                                 double shift = 0.0) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> z(0.0, 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  base::Transitions t;
  t.Resize(n, 4, 2);
  t.rewards.setOnes();
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int k = 0; k < 4; ++k) t.states(i, k) = z(rng) + (k == 0 ? shift : 0.0);
    t.actions(i) = t.states(i, 0) + 0.5 * z(rng) > 0 ? 1 : 0;
    for (int k = 0; k < 4; ++k) t.next_states(i, k) = t.states(i, k) + 0.1 * z(rng);
    t.done(i) = u(rng) < 0.05 ? 1.0 : 0.0;
  }
  return t;
}

}  // namespace rkhs::testing
