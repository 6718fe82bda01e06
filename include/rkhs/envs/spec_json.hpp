// rkhs/envs/spec_json.hpp — the one writer of an environment's spec: `rkhs env info`, the
// `env_spec` block of every summary.json and the `spec` dict of Python's rkhs.Env / VectorEnv
// are this JSON object, with one key set:
//
//   name, description          the registry's name and one-line description
//   backend, backend_description
//   obs_dim, obs_low, obs_high observation size and declared bounds ("inf" / "-inf" for
//                              unbounded components)
//   num_actions                discrete actions 0 .. num_actions - 1
//   state_dim, state_names     the physical state's size and column names (`env trace`)
//   dt                         [s] one decision step (0 for the bandit)
//   max_episode_steps          the TimeLimit in force (0: none)
//   reward_threshold           Gymnasium's "solved" return, or null
//   optimal_action             the known optimal action (the bandit's best arm), or null
//   parameters                 {key: value} of every parameter the backend reads, with the
//                              options applied (typed: numbers, booleans, strings, lists)
#pragma once

#include <string>

#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::envs {

/// The spec of environment `name` built with `options` (MakeEnvironment's), as compact JSON
/// text with the keys above. Throws rkhs::Error as MakeEnvironment does.
std::string EnvSpecJson(const std::string& name, const EnvOptions& options = {});
/// The same for an environment already built by MakeEnvironment(name, options): `spec` is its
/// spec() (saves building it again).
std::string EnvSpecJson(const std::string& name, const EnvOptions& options,
                        const rl::EnvSpec& spec);

}  // namespace rkhs::envs
