// rkhs/experiments/ppo_experiment.hpp — the RKHS-PPO experiment kind: TOML config schema (strict
// keys, documented defaults) and execution of one run through rkhs::policy::RkhsPpo.
#pragma once

#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"

namespace rkhs::experiments {

/// The driver of `rkhs run` / `rkhs sweep` for RKHS-PPO configs (experiments/configs/*.toml).
ExperimentDriver PpoExperimentDriver();

/// A commented TOML config with every key at its default (`rkhs run --print-defaults`).
std::string PpoDefaultConfig();

/// The registry entry of kind "ppo" (the default kind).
ExperimentKind PpoExperimentKind();

}  // namespace rkhs::experiments
