// Private helpers shared by the environment implementations (not installed, not public).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs::internal {

using base::Fail;

/// Adds the fields every classic-control task's parameters share, the uniform reset draw and
/// Gymnasium's float32 observations, with the rule reset_low < reset_high.
template <typename P>
base::OptionSchema<P>& AddResetAndObservationFields(base::OptionSchema<P>& schema) {
  return schema
      .Add("reset_low", &P::reset_low, "lower end of the uniform initial-state draw",
           base::Finite())
      .Add("reset_high", &P::reset_high, "upper end of the uniform initial-state draw",
           base::Finite())
      .Add("float32_observations", &P::float32_observations,
           "round observations to float32 as Gymnasium does (the state stays float64)")
      .Check([](const P& p) {
        return p.reset_low < p.reset_high
                   ? std::string()
                   : FieldValue("reset_low", p.reset_low) + ", " +
                         FieldValue("reset_high", p.reset_high) + ": need low < high";
      });
}

/// Smallest float32 >= x, as a double: the declared bound of a float32 Box.
double Float32Above(double x);

/// The spec fields every classic-control task fills alike (name, backend, sizes, a four-number
/// state with these column names, the decision step and the "solved" return); the task adds
/// its observation bounds.
template <typename Task>
rl::EnvSpec ClassicSpec(const std::string& backend, std::vector<std::string> state_names,
                        double dt) {
  rl::EnvSpec spec;
  spec.name = Task::kName;
  spec.backend = backend;
  spec.obs_dim = Task::kObsDim;
  spec.state_dim = 4;
  spec.num_actions = Task::kNumActions;
  spec.state_names = std::move(state_names);
  spec.dt = dt;
  spec.reward_threshold = Task::kRewardThreshold;
  return spec;
}

}  // namespace rkhs::envs::internal
