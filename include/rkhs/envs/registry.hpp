// rkhs/envs/registry.hpp — the environments built by name (gym.make's role; OpenSpiel's game
// registry). Each environment registers once (its entry function next to its code, listed in
// src/envs/registry.cpp): name, description, backends with their factories, the EnvOptions keys
// that apply to each backend, its constants, its default time limit and reward threshold.
// MakeEnvironment, EnvOptions::IsValid, `rkhs env info` / `env trace`, the experiments' `[env]`
// table and the conformance suite all read this one table.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/options.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {

/// How MakeEnvironment builds an environment. Fields that do not apply to the chosen
/// environment and backend must keep their defaults (IsValid says which one does not; the
/// registry lists which apply). The keys of Schema() are the `[env]` keys of a config.
struct EnvOptions {
  /// "analytic" (Gymnasium's equations) or "box2d" (Box2D 2.4 physics). The bandit has only
  /// "analytic". Default analytic: Gymnasium-exact and fastest.
  std::string backend = "analytic";
  /// TimeLimit length: -1 uses the registered default (500 for cartpole and acrobot, none for
  /// the one-step bandit); 0 returns the raw environment (never truncates); n > 0 wraps in
  /// TimeLimit(n).
  int max_episode_steps = -1;
  /// Integration sub-steps per decision step; 0 uses the backend's default (analytic: 1, i.e.
  /// Gymnasium exactly; box2d CartPole: 1; box2d Acrobot: 10, see acrobot.hpp).
  int substeps = 0;
  /// CartPole analytic: "euler" (Gymnasium's default explicit Euler) or "semi-implicit"
  /// (velocities first, then positions: Gymnasium's alternative, Box2D's scheme). Empty:
  /// euler. Acrobot analytic accepts only "rk4" or empty.
  std::string integrator;
  /// box2d: solver iterations per b2World::Step; 0 / -1 use the backend defaults.
  int velocity_iterations = 0;
  int position_iterations = -1;
  /// Round observations to float32 as Gymnasium does (internal state stays float64).
  bool float32_observations = true;
  /// Acrobot: uniform torque noise U(-n, n) added to every action (Gymnasium's
  /// torque_noise_max). Default 0, as in Acrobot-v1.
  double torque_noise_max = 0.0;
  /// Bandit: number of arms K >= 2 (default 5, as in the seed's experiments).
  int num_arms = 5;
  /// Bandit: success probabilities (size K, in [0, 1]); empty draws them U[0, 1) from
  /// arm_seed.
  std::vector<double> arm_probabilities;
  /// Bandit: seed of the probability draw (independent of the reward stream's Reset seed).
  std::uint64_t arm_seed = 0;

  /// Every field once: key (the field name), one-line description, rule.
  static const base::OptionSchema<EnvOptions>& Schema();
  /// True if the options are valid for environment `name` (a registered name, one of its
  /// backends, every field's rule, only keys that apply changed, and values the environment
  /// accepts); otherwise false with the reason.
  bool IsValid(const std::string& name, std::string* why) const;
};

/// One named value describing a backend (`rkhs env info` "constants"): a physical constant or
/// a default setting.
struct EnvConstant {
  std::string key;
  base::ValueKind kind = base::ValueKind::kReal;  ///< how `text` reads
  std::string text;                               ///< its base/options.hpp text form
  std::string description;                        ///< one line, with units
};

/// A backend of a registered environment.
struct EnvBackend {
  std::string name;         ///< "analytic", "box2d"
  std::string description;  ///< one line
  /// The EnvOptions keys that apply besides `backend` and `max_episode_steps` (which always
  /// do); every other key must keep its default.
  std::vector<std::string> keys;
  /// Builds the raw environment (no TimeLimit) from options whose keys were checked; throws
  /// rkhs::Error naming the field for a value the environment refuses.
  std::function<std::unique_ptr<rl::Environment>(const EnvOptions&)> make;
  /// The backend's constants and default settings, with descriptions.
  std::function<std::vector<EnvConstant>()> constants;
};

/// What the registry knows of one environment (Gymnasium's registration).
struct EnvironmentEntry {
  std::string name;         ///< "cartpole", "acrobot", "bandit"
  std::string description;  ///< one line, with the source
  std::vector<EnvBackend> backends;
  /// TimeLimit applied when EnvOptions::max_episode_steps = -1; 0: none (the one-step bandit).
  int max_episode_steps = 0;
  /// Gymnasium's "solved" return, if any (also in every spec the factory makes).
  std::optional<double> reward_threshold;
  /// EnvOptions keys always written to a resolved config, because they identify the instance
  /// (the bandit's arms); other keys are written when they differ from their defaults.
  std::vector<std::string> recorded_keys;
};

/// Every registered environment, in registration order.
const std::vector<EnvironmentEntry>& Environments();
/// The entry of `name`; throws rkhs::Error "env = NAME: unknown (known: ...)".
const EnvironmentEntry& FindEnvironment(const std::string& name);
/// The backend `backend` of `name`; throws rkhs::Error for an unknown name or backend.
const EnvBackend& FindBackend(const std::string& name, const std::string& backend);
/// Registered environment names: {"cartpole", "acrobot", "bandit"}.
std::vector<std::string> EnvironmentNames();
/// Backends of `name`: {"analytic", "box2d"} or {"analytic"}; throws for an unknown name.
std::vector<std::string> EnvironmentBackends(const std::string& name);
/// The EnvOptions fields that apply to `name` with `backend`, in schema order.
std::vector<base::FieldInfo> EnvironmentParameters(const std::string& name,
                                                   const std::string& backend);

/// Builds environment `name` with `options`, wrapped in TimeLimit as gym.make does (see
/// EnvOptions::max_episode_steps). Throws rkhs::Error naming the field and value for an unknown
/// name or backend or invalid options.
std::unique_ptr<rl::Environment> MakeEnvironment(const std::string& name,
                                                 const EnvOptions& options = {});

}  // namespace rkhs::envs
