// testing/transitions.hpp — Transitions of one-dimensional states (tabular problems whose state
// is the cell index), sized for a test to fill in.
#pragma once

#include <Eigen/Dense>

#include "rkhs/base/transitions.hpp"

namespace rkhs::testing {

/// `t` with `num_actions` actions and room for n transitions of 1-D states with the expected
/// form's pi(. | s') columns: states, next_states, actions, rewards, done and next_action_probs
/// resized (their values unset; next_actions left as they are).
inline void ResizeScalarTransitions(base::Transitions& t, Eigen::Index n, int num_actions) {
  t.Resize(n, 1, num_actions);
  t.next_action_probs.resize(n, num_actions);
}

}  // namespace rkhs::testing
