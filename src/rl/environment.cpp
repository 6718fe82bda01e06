// The environment interface's shared pieces: argument checks and the allocating Step.
#include "rkhs/rl/environment.hpp"

#include <cmath>
#include <sstream>

#include "rkhs/base/error.hpp"

namespace rkhs::rl {

StepResult Environment::Step(int action) {
  StepResult result;
  result.obs.resize(spec().obs_dim);
  const StepOutcome out = StepInto(action, result.obs);
  result.reward = out.reward;
  result.terminated = out.terminated;
  result.truncated = out.truncated;
  return result;
}

void CheckAction(int action, int num_actions) {
  if (action < 0 || action >= num_actions) {
    std::ostringstream os;
    os << "action = " << action << ": must be in [0, " << num_actions << ")";
    throw Error(os.str());
  }
}

void CheckState(const Eigen::Ref<const Eigen::VectorXd>& state, int dim, const char* field) {
  if (state.size() != dim) {
    std::ostringstream os;
    os << field << " has " << state.size() << " entries: must have " << dim;
    throw Error(os.str());
  }
  for (Eigen::Index i = 0; i < state.size(); ++i) {
    if (!std::isfinite(state(i))) {
      throw Error(FieldValue(std::string(field) + "[" + std::to_string(i) + "]", state(i)) +
                  ": must be finite");
    }
  }
}

}  // namespace rkhs::rl
