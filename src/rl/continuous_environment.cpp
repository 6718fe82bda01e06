#include "rkhs/rl/continuous_environment.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"

namespace rkhs::rl {

StepResult ContinuousEnvironment::Step(const Eigen::Ref<const Eigen::VectorXd>& action) {
  return StepAllocating(*this, action);
}

Eigen::VectorXd ClipAction(const Eigen::Ref<const Eigen::VectorXd>& action,
                           const ContinuousEnvSpec& spec) {
  if (action.size() != spec.action_dim)
    throw Error("action: " + std::to_string(action.size()) + " components, " + spec.name +
                " takes " + std::to_string(spec.action_dim));
  if (!action.allFinite()) throw Error("action: not finite");
  return action.cwiseMax(spec.action_low).cwiseMin(spec.action_high);
}

}  // namespace rkhs::rl
