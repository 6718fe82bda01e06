// rkhs/rl/continuous_environment.hpp — the interface of an episodic environment with a
// continuous (Box) action space, next to the discrete rl::Environment (environment.hpp), whose
// contract every discrete trainer relies on and which this file does not touch.
//
// Semantics are those of rl::Environment (Gymnasium 1.x):
//   * Reset(seed) reseeds the environment's own generator and draws an initial state; Reset()
//     draws the next initial state from the same generator (never seeded: as if seeded with 0).
//   * Step(action) returns {obs, reward, terminated, truncated}; raw environments never truncate
//     (ContinuousTimeLimit does). The action is a vector of spec().action_dim finite numbers and
//     is CLIPPED to the box [action_low, action_high] before it acts (Gymnasium's Pendulum-v1
//     clips its torque); a non-finite component or a wrong size throws rkhs::Error.
//   * Stepping before the first Reset / SetState or after a terminal step throws rkhs::Error.
//   * Clone() is an independent deep copy (state, generator, flags).
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit_core.hpp"

namespace rkhs::rl {

/// What a continuous-action environment observes, accepts and how long one step is.
struct ContinuousEnvSpec {
  std::string name;             ///< registry name: "pendulum"
  std::string backend;          ///< "analytic"
  int obs_dim = 0;              ///< length of every observation
  Eigen::VectorXd obs_low;      ///< declared lower bounds (may be -inf)
  Eigen::VectorXd obs_high;     ///< declared upper bounds (may be +inf)
  int action_dim = 0;           ///< length of an action
  Eigen::VectorXd action_low;   ///< the Box's lower bounds (actions are clipped to them)
  Eigen::VectorXd action_high;  ///< the Box's upper bounds
  int state_dim = 0;            ///< length of state() / SetState()
  std::vector<std::string> state_names;
  double dt = 0.0;            ///< simulated seconds per Step
  int max_episode_steps = 0;  ///< set by ContinuousTimeLimit; 0 for a raw environment
  std::optional<double> reward_threshold;
};

/// An episodic environment with a Box action space.
class ContinuousEnvironment {
 public:
  virtual ~ContinuousEnvironment() = default;

  virtual const ContinuousEnvSpec& spec() const = 0;
  virtual Eigen::VectorXd Reset(std::uint64_t seed) = 0;
  virtual Eigen::VectorXd Reset() = 0;
  /// Advances one step with `action` (clipped to the box), writing the new observation into
  /// `obs` (size obs_dim).
  virtual StepOutcome StepInto(const Eigen::Ref<const Eigen::VectorXd>& action,
                               Eigen::Ref<Eigen::VectorXd> obs) = 0;
  /// Allocating convenience form of StepInto.
  StepResult Step(const Eigen::Ref<const Eigen::VectorXd>& action);
  virtual Eigen::VectorXd state() const = 0;
  /// Starts an episode from `state` (the generator is not touched); rkhs::Error for a wrong
  /// size or a non-finite entry.
  virtual void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) = 0;
  virtual Eigen::VectorXd Observation() const = 0;
  virtual std::unique_ptr<ContinuousEnvironment> Clone() const = 0;
};

/// `action` clipped to [low, high] componentwise; rkhs::Error "action: ..." for a wrong size or a
/// non-finite component.
Eigen::VectorXd ClipAction(const Eigen::Ref<const Eigen::VectorXd>& action,
                           const ContinuousEnvSpec& spec);

/// Gymnasium's TimeLimit for a continuous environment: `truncated` on the max_episode_steps-th
/// step since the last Reset / SetState.
class ContinuousTimeLimit final
    : public TimeLimitCore<ContinuousTimeLimit, ContinuousEnvironment,
                           const Eigen::Ref<const Eigen::VectorXd>&> {
 public:
  ContinuousTimeLimit(std::unique_ptr<ContinuousEnvironment> env, int max_episode_steps)
      : TimeLimitCore(std::move(env), max_episode_steps, "ContinuousTimeLimit") {}
};

}  // namespace rkhs::rl
