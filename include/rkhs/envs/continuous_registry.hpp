// rkhs/envs/continuous_registry.hpp — the environments with a continuous action space, built by
// name: a table parallel to registry.hpp's (whose entries build rl::Environment, the discrete
// interface every discrete trainer takes). Same parameter machinery: each entry carries its
// parameters struct's schema (EnvParameterSchema::Of<P>()), so unknown keys, malformed values and
// broken rules are refused naming the key. `rkhs env info` and `rkhs env list` show both tables.
#pragma once

#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/continuous_environment.hpp"

namespace rkhs::envs {

struct ContinuousEnvironmentEntry {
  std::string name;         ///< "pendulum"
  std::string description;  ///< one line, with the source
  EnvParameterSchema parameters;
  std::string backend = "analytic";  ///< the one backend
  std::string backend_description;
  /// Builds the raw environment (no time limit) from checked parameters.
  std::function<std::unique_ptr<rl::ContinuousEnvironment>(const EnvParameters&)> make;
  int max_episode_steps = 0;  ///< the default time limit
  std::optional<double> reward_threshold;
};

/// The built-in continuous environments: {Pendulum}.
const std::deque<ContinuousEnvironmentEntry>& ContinuousEnvironments();
/// The entry of `name`, or nullptr.
const ContinuousEnvironmentEntry* FindContinuousEnvironment(const std::string& name);
/// Builds `name` with `parameters`, wrapped in ContinuousTimeLimit (max_episode_steps -1: the
/// registered default; 0: raw; n > 0: n). Throws rkhs::Error naming the key for an unknown name,
/// an unknown parameter or an invalid value.
std::unique_ptr<rl::ContinuousEnvironment> MakeContinuousEnvironment(
    const std::string& name, const EnvParameters& parameters = {}, int max_episode_steps = -1);
/// The spec of `name` with `parameters` as JSON text: the keys of EnvSpecJson with num_actions
/// replaced by action_dim, action_low, action_high.
std::string ContinuousEnvSpecJson(const std::string& name, const EnvParameters& parameters = {},
                                  int max_episode_steps = -1);

}  // namespace rkhs::envs
