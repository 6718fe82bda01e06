// rkhs/experiments/ppo_experiment.hpp — the RKHS-PPO experiment kind: TOML config schema (strict
// keys, documented defaults) and execution of one run through rkhs::policy::RkhsPpo.
#pragma once

#include <string>

#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"

namespace rkhs::experiments {

/// An RKHS-PPO config resolved: experiment name, environment, trainer options (`options`), and
/// the resolved TOML (every key with its value).
using PpoRunConfig = Run<policy::RkhsPpo::Options>;
/// Reads and validates a config of kind ppo; throws rkhs::Error naming the key on bad input.
PpoRunConfig ResolvePpoConfig(const toml::table& config);

/// The driver of `rkhs run` / `rkhs sweep` for RKHS-PPO configs (experiments/configs/*.toml).
ExperimentDriver PpoExperimentDriver();

/// The registry entry of kind "ppo" (the default kind).
ExperimentKind PpoExperimentKind();

}  // namespace rkhs::experiments
