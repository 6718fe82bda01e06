// rkhs/irl/expert.hpp — IRL cases built from an MDP whose reward is known: the expert is the
// soft-optimal policy (entropy weight 1) of the MDP's own theta, as in seed 000's two-state
// experiment ("expert = soft-optimal policy of the true reward").
#pragma once

#include "rkhs/irl/dual.hpp"
#include "rkhs/tabular/mdp.hpp"

namespace rkhs::irl {

/// `mdp` with expert_occupancy = the normalized discounted occupancy of the soft-optimal policy
/// of mdp.theta . psi, and theta then set to zeros (the usual start of an IRL run). By default the
/// soft values are solved by policy iteration to 1e-13 so the expert is exact to round-off
/// (large MDPs: pass value iteration).
tabular::TabularMdp WithSoftOptimalExpert(tabular::TabularMdp mdp);
tabular::TabularMdp WithSoftOptimalExpert(tabular::TabularMdp mdp, const DualOptions& options);

}  // namespace rkhs::irl
