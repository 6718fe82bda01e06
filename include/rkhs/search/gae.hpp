// rkhs/search/gae.hpp — generalized advantage estimation (Schulman et al. 2016) on one
// environment's consecutive transitions, with Gymnasium's two kinds of episode end kept apart:
//   delta_t = r_t + gamma (1 - terminated_t) V(s'_t) - V(s_t),
//   A_t = delta_t + gamma lambda (1 - end_t) A_{t+1},   end_t = terminated_t or truncated_t,
// and A_{T-1} = delta_{T-1} at the end of the segment. A truncated episode (time limit) still
// bootstraps from V(s'_t) of its last observation; a terminated one does not. Returns (the value
// targets) are A_t + V(s_t).
#pragma once

#include <Eigen/Dense>

namespace rkhs::search {

struct Advantages {
  Eigen::VectorXd advantages;
  Eigen::VectorXd returns;
};

/// All vectors of one length T >= 1 (rkhs::Error otherwise); terminated / truncated are 0 or 1.
/// gamma, lambda in [0, 1].
Advantages GeneralizedAdvantages(const Eigen::Ref<const Eigen::VectorXd>& rewards,
                                 const Eigen::Ref<const Eigen::VectorXd>& values,
                                 const Eigen::Ref<const Eigen::VectorXd>& next_values,
                                 const Eigen::Ref<const Eigen::VectorXd>& terminated,
                                 const Eigen::Ref<const Eigen::VectorXi>& truncated, double gamma,
                                 double lambda);

}  // namespace rkhs::search
