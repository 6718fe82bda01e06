// rkhs/rl/environment.hpp — the environment interface (docs/design.md §5), its TimeLimit wrapper,
// the registry that builds environments by name, and the rollout helper that collects
// rkhs::base::Transitions from a policy.
//
// Semantics follow Gymnasium 1.x (docs/environments.md, "Constants"):
//   * Reset(seed) reseeds the environment's own generator and draws an initial state;
//     Reset() draws the next initial state from the same generator (a fresh environment that
//     was never seeded behaves as if seeded with 0: there is no hidden entropy source).
//   * Step(action) returns {obs, reward, terminated, truncated}. Raw environments never
//     truncate; truncation is the TimeLimit wrapper's job (500 steps for CartPole-v1 and
//     Acrobot-v1), so that `terminated` means a true terminal state only.
//   * Stepping before the first Reset / SetState, or after a terminal step, throws
//     rkhs::Error (Gymnasium's OrderEnforcing refuses the first; it lets the second through
//     with a warning and undefined results — here it is an error).
//
// Observations are Eigen::VectorXd. By default every component is rounded to the nearest
// float32 (as Gymnasium returns float32 arrays) while the internal state of the analytic
// backends stays float64; set `float32_observations = false` in the environment's parameters
// to observe the unrounded state.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "rkhs/base/random.hpp"

namespace rkhs::base {
class StateArchive;  // rkhs/base/state_archive.hpp
}  // namespace rkhs::base

namespace rkhs::rl {

/// Rounds to the nearest float32 and back (Gymnasium's float32 observations).
inline double RoundToFloat32(double x) { return static_cast<double>(static_cast<float>(x)); }

/// What an environment observes, accepts and how long one step is.
struct EnvSpec {
  std::string name;                      ///< registry name: "cartpole", "acrobot", "bandit"
  std::string backend;                   ///< "analytic" or "box2d" (the bandit is "analytic")
  int obs_dim = 0;                       ///< length of every observation
  Eigen::VectorXd obs_low;               ///< obs_dim declared lower bounds (may be -inf)
  Eigen::VectorXd obs_high;              ///< obs_dim declared upper bounds (may be +inf)
  int num_actions = 0;                   ///< actions are 0, ..., num_actions - 1
  int state_dim = 0;                     ///< length of state() / SetState() (0 for the bandit)
  std::vector<std::string> state_names;  ///< state_dim column names (env trace)
  /// The observation is the state itself (float32-rounded if asked): CartPole. `env trace`
  /// then prints no separate observation columns.
  bool observation_is_state = false;
  double dt = 0.0;            ///< simulated seconds per Step (0 where time is not physical)
  int max_episode_steps = 0;  ///< set by TimeLimit; 0 for a raw environment (no truncation)
  std::optional<double> reward_threshold;  ///< Gymnasium's "solved" return, if any
  /// The action that is best in every state, where one exists independently of the state (a
  /// bandit's optimal arm): experiments report how often the policy takes it. Empty otherwise.
  std::optional<int> optimal_action;
};

/// Reward and flags of one step (the non-allocating form of StepResult).
struct StepOutcome {
  double reward = 0.0;
  bool terminated = false;  ///< the new state is terminal (the MDP's own end)
  bool truncated = false;   ///< the episode was cut short (time limit); never set by raw envs
};

/// What Step returns (Gymnasium's 4-tuple without `info`).
struct StepResult {
  Eigen::VectorXd obs;
  double reward = 0.0;
  bool terminated = false;
  bool truncated = false;
};

/// The allocating Step of both environment interfaces (Environment, ContinuousEnvironment):
/// env.StepInto(action, ...) into a fresh observation of spec().obs_dim.
template <class Env, class Action>
StepResult StepAllocating(Env& env, const Action& action) {
  StepResult result;
  result.obs.resize(env.spec().obs_dim);
  const StepOutcome out = env.StepInto(action, result.obs);
  result.reward = out.reward;
  result.terminated = out.terminated;
  result.truncated = out.truncated;
  return result;
}

/// An episodic environment with discrete actions.
class Environment {
 public:
  virtual ~Environment() = default;

  virtual const EnvSpec& spec() const = 0;

  /// Reseeds the owned generator with `seed`, draws an initial state, returns its observation.
  virtual Eigen::VectorXd Reset(std::uint64_t seed) = 0;
  /// Draws the next initial state from the owned generator (no reseeding).
  virtual Eigen::VectorXd Reset() = 0;

  /// Advances one step, writing the new observation into `obs` (size spec().obs_dim).
  /// Throws rkhs::Error for an action outside [0, num_actions), before the first Reset, or
  /// after a terminal step.
  virtual StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) = 0;
  /// Allocating convenience form of StepInto.
  StepResult Step(int action);

  /// The current physical state (spec().state_dim numbers, float64; see each environment).
  virtual Eigen::VectorXd state() const = 0;
  /// Starts an episode from `state` (as Reset does, but with a given state; the generator is
  /// not touched). Throws rkhs::Error if state.size() != spec().state_dim or it is not finite.
  virtual void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) = 0;
  /// The observation of the current state.
  virtual Eigen::VectorXd Observation() const = 0;

  /// An independent deep copy (state, generator, episode flags); stepping one does not affect
  /// the other, and both evolve identically under the same actions.
  virtual std::unique_ptr<Environment> Clone() const = 0;

  /// The environment's dynamic state (the physical state, the generator, the episode flags, a
  /// TimeLimit's step count) as base::StateArchive fields, in both directions: an environment
  /// built with the same name and options that loads the saved fields continues exactly as the
  /// saved one would, step for step and draw for draw (Python's pickle of rkhs.Env). The
  /// parameters are not saved (they come from the options). The default throws rkhs::Error
  /// naming the environment: its state cannot be saved.
  virtual void TransferState(base::StateArchive& ar);
  /// Gymnasium's `reset(options={"low": low, "high": high})` of CartPole and Acrobot: reseeds
  /// the generator with `seed` if one is given (as Reset(seed)), then draws the initial state
  /// with every component ~ U[low, high) instead of the environment's own reset range; low <=
  /// high, both finite (rkhs::Error naming them otherwise). The default throws rkhs::Error: the
  /// environment has no such uniform initial-state draw.
  virtual Eigen::VectorXd ResetInRange(std::optional<std::uint64_t> seed, double low, double high);
};

/// Throws rkhs::Error naming options['low'] / options['high'] unless both are finite and
/// low <= high (Environment::ResetInRange's bounds).
void CheckResetRange(double low, double high);
/// Throws rkhs::Error "action = A: must be in [0, n)" unless 0 <= action < n.
void CheckAction(int action, int num_actions);
/// Throws rkhs::Error naming `field` unless state has `dim` finite entries.
void CheckState(const Eigen::Ref<const Eigen::VectorXd>& state, int dim, const char* field);

/// Gymnasium's TimeLimit: counts steps since the last reset and sets `truncated` on the step at

}  // namespace rkhs::rl
