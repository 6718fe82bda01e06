// rkhs/envs/registry.hpp — the environments built by name (gym.make's role): options, names,
// backends and the factory.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {


/// How MakeEnvironment builds an environment. Fields that do not apply to the chosen
/// environment must keep their defaults (IsValid says which one does not).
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

  /// True if the options are valid for environment `name`; otherwise false with the reason.
  bool IsValid(const std::string& name, std::string* why) const;
};

/// Registered environment names: {"cartpole", "acrobot", "bandit"}.
std::vector<std::string> EnvironmentNames();
/// Backends of `name`: {"analytic", "box2d"} or {"analytic"}; throws for an unknown name.
std::vector<std::string> EnvironmentBackends(const std::string& name);

/// Builds environment `name` ("cartpole", "acrobot", "bandit") with `options`, wrapped in
/// TimeLimit as gym.make does (see EnvOptions::max_episode_steps). Throws rkhs::Error naming
/// the field and value for an unknown name or backend or invalid options.
std::unique_ptr<rl::Environment> MakeEnvironment(const std::string& name,
                                             const EnvOptions& options = {});

}  // namespace rkhs::envs
