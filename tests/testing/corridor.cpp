// The corridor fixture (corridor.hpp).
#include "testing/corridor.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"

namespace rkhs::testing {

bool Corridor::Options::IsValid(std::string* why) const {
  if (num_cells < 2) return base::Fail(why, FieldValue("num_cells", num_cells) + ": must be >= 2");
  return true;
}

Corridor::Corridor(Options options) : options_(options) {
  std::string why;
  if (!options_.IsValid(&why)) throw Error("corridor: " + why);
  spec_.name = "corridor";
  spec_.backend = "analytic";
  spec_.obs_dim = 1;
  spec_.obs_low = Eigen::VectorXd::Zero(1);
  spec_.obs_high = Eigen::VectorXd::Constant(1, options_.num_cells - 1.0);
  spec_.num_actions = 2;
  spec_.state_dim = 1;
  spec_.state_names = {"cell"};
  spec_.observation_is_state = true;
}

Eigen::VectorXd Corridor::Reset(std::uint64_t) { return Reset(); }

Eigen::VectorXd Corridor::Reset() {
  cell_ = 0;
  ready_ = true;
  terminated_ = false;
  return Observation();
}

rl::StepOutcome Corridor::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  if (obs.size() != 1) throw Error(FieldValue("obs size", obs.size()) + ": must be 1");
  rl::CheckAction(action, 2);
  if (!ready_) throw Error("corridor: Step before Reset");
  if (terminated_) throw Error("corridor: Step after a terminal step; call Reset");
  cell_ = action == 1 ? cell_ + 1 : (cell_ > 0 ? cell_ - 1 : 0);
  terminated_ = cell_ == options_.num_cells - 1;
  obs(0) = cell_;
  return {.reward = -1.0, .terminated = terminated_, .truncated = false};
}

Eigen::VectorXd Corridor::state() const { return Eigen::VectorXd::Constant(1, cell_); }

void Corridor::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  rl::CheckState(state, 1, "state");
  const double c = state(0);
  if (c != std::floor(c) || c < 0 || c > options_.num_cells - 2) {
    throw Error(FieldValue("state[0]", c) + ": must be an integer cell in [0, " +
                std::to_string(options_.num_cells - 2) + "]");
  }
  cell_ = static_cast<int>(c);
  ready_ = true;
  terminated_ = false;
}

std::unique_ptr<rl::Environment> Corridor::Clone() const {
  return std::make_unique<Corridor>(*this);
}

}  // namespace rkhs::testing
