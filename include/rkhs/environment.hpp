// rkhs/environment.hpp — the environment interface of rkhs::envs (DESIGN.md section 5,
// STYLE.md points 7-9), its TimeLimit wrapper, the registry that builds environments by name,
// and the rollout helper that collects rkhs::Transitions from a policy.
//
// Semantics follow Gymnasium 1.x (`../shared/envs-spec.md`):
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

#include "rkhs/transitions.hpp"

namespace rkhs::envs {

// ---- random numbers -------------------------------------------------------------------------

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mix. Used to turn
/// small consecutive seeds into well-separated generator seeds.
inline std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

/// The generator every environment owns: std::mt19937_64 seeded with SplitMix64(seed).
/// `stream` selects an independent stream for the same seed (e.g. the policy's stream in the
/// rollout helper) via SplitMix64(seed ^ SplitMix64(stream)).
inline std::mt19937_64 MakeGenerator(std::uint64_t seed, std::uint64_t stream = 0) {
  return std::mt19937_64(SplitMix64(stream == 0 ? seed : seed ^ SplitMix64(stream)));
}

/// Uniform double in [0, 1) from the top 53 bits of one draw. Unlike
/// std::uniform_real_distribution its result is the same with every standard library.
inline double Uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

/// Uniform double in [low, high).
inline double UniformReal(std::mt19937_64& rng, double low, double high) {
  return low + (high - low) * Uniform01(rng);
}

/// Uniform integer in [0, n) for n >= 1, by rejection (the same on every platform, unlike
/// std::uniform_int_distribution).
int UniformInt(std::mt19937_64& rng, int n);

/// Samples an index from `probs` (non-negative, summing to 1) by inversion with one uniform.
int SampleIndex(const Eigen::Ref<const Eigen::VectorXd>& probs, std::mt19937_64& rng);

/// Rounds to the nearest float32 and back (Gymnasium's float32 observations).
inline double RoundToFloat32(double x) { return static_cast<double>(static_cast<float>(x)); }

// ---- spaces and steps --------------------------------------------------------------------------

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
  double dt = 0.0;            ///< simulated seconds per Step (0 where time is not physical)
  int max_episode_steps = 0;  ///< set by TimeLimit; 0 for a raw environment (no truncation)
  std::optional<double> reward_threshold;  ///< Gymnasium's "solved" return, if any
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
};

/// Throws rkhs::Error "action = A: must be in [0, n)" unless 0 <= action < n.
void CheckAction(int action, int num_actions);
/// Throws rkhs::Error naming `field` unless state has `dim` finite entries.
void CheckState(const Eigen::Ref<const Eigen::VectorXd>& state, int dim, const char* field);

/// Gymnasium's TimeLimit: counts steps since the last reset and sets `truncated` on the step at
/// which the count reaches max_episode_steps (also when that step is terminal: then both flags
/// are set). Stepping on after truncation is allowed and keeps `truncated` set, as in Gymnasium.
class TimeLimit final : public Environment {
 public:
  static constexpr int kDefaultMaxEpisodeSteps = 500;  ///< CartPole-v1 and Acrobot-v1

  /// Throws rkhs::Error if env is null or max_episode_steps < 1.
  explicit TimeLimit(std::unique_ptr<Environment> env,
                     int max_episode_steps = kDefaultMaxEpisodeSteps);

  const EnvSpec& spec() const override { return spec_; }
  Eigen::VectorXd Reset(std::uint64_t seed) override;
  Eigen::VectorXd Reset() override;
  StepOutcome StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) override;
  Eigen::VectorXd state() const override { return env_->state(); }
  void SetState(const Eigen::Ref<const Eigen::VectorXd>& state) override;
  Eigen::VectorXd Observation() const override { return env_->Observation(); }
  std::unique_ptr<Environment> Clone() const override;

  /// Steps taken since the last Reset / SetState.
  int elapsed_steps() const { return elapsed_; }
  /// The wrapped environment.
  Environment& inner() { return *env_; }
  const Environment& inner() const { return *env_; }

 private:
  std::unique_ptr<Environment> env_;
  EnvSpec spec_;
  int elapsed_ = 0;
};

// ---- the registry -------------------------------------------------------------------------------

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
std::unique_ptr<Environment> MakeEnvironment(const std::string& name,
                                             const EnvOptions& options = {});

// ---- rollouts
// -------------------------------------------------------------------------------------

/// Samples an action for an observation, using the rollout's policy generator.
using Policy = std::function<int(const Eigen::VectorXd& obs, std::mt19937_64& rng)>;
/// pi(. | obs): num_actions non-negative probabilities summing to 1 (within 1e-9).
using ActionProbabilities = std::function<Eigen::VectorXd(const Eigen::VectorXd& obs)>;

/// A policy that samples from `probs` (one uniform draw per action, by inversion).
Policy SamplingPolicy(ActionProbabilities probs);
/// The uniformly random policy over num_actions actions.
Policy UniformRandomPolicy(int num_actions);

/// What one RolloutCollector::Collect call returns.
struct Rollout {
  /// The n transitions, INTERFACES.md's fields: states are observations, `done` is 1 only for
  /// a terminal next state (truncation is 0). next_actions (when recorded) is the action the
  /// policy draws at s'_i: for a transition that does not end its episode it is exactly
  /// a_{i+1}; at an episode end it is drawn but never executed. next_action_probs (when a
  /// probabilities callable is given) is pi(. | s'_i).
  Transitions data;
  /// n flags, 1 where the episode was cut by the time limit at transition i and s'_i is not
  /// terminal (s'_i is then the last observation of that episode, not a reset state; it still
  /// bootstraps, done = 0).
  Eigen::VectorXi truncated;
  /// Undiscounted returns and lengths of the episodes that ended (terminated or truncated)
  /// during this call, in order. An episode that started in an earlier call is counted whole.
  std::vector<double> episode_returns;
  std::vector<int> episode_lengths;
  /// Mean of episode_returns, or NaN when no episode ended in this call.
  double MeanEpisodeReturn() const;
};

/// Steps an environment with a policy and collects transitions; with continue_episodes the
/// episode in progress carries over from one Collect call to the next (the PPO loop calls
/// Collect(n_k) once per iteration with the current policy).
class RolloutCollector {
 public:
  struct Options {
    /// Seed of the first env.Reset(seed) and of the policy generator (an independent stream
    /// of the same seed). Later episodes use env.Reset() (the environment's own stream).
    std::uint64_t seed = 0;
    /// Keep the episode in progress across Collect calls (true, the PPO setting) or start
    /// every call with a fresh episode (false; the unfinished episode is dropped, uncounted).
    bool continue_episodes = true;
    /// Record next_actions (a'_i ~ pi(. | s'_i)). Default true: the sampled form needs it and
    /// it costs one policy call per step that is reused as the next step's action.
    bool record_next_actions = true;

    /// Every combination of the fields above is valid; kept for the Options idiom.
    bool IsValid(std::string* why) const;
  };

  /// Takes ownership of env. Throws rkhs::Error if env is null or options are invalid.
  RolloutCollector(std::unique_ptr<Environment> env, Options options);
  explicit RolloutCollector(std::unique_ptr<Environment> env)
      : RolloutCollector(std::move(env), Options{}) {}

  /// Collects num_steps >= 1 transitions with `policy`. If `probs` is given, also records
  /// pi(. | s'_i) for every transition (throws rkhs::Error if it returns a wrong-sized or
  /// non-normalised vector). The first action of each call is drawn from the policy given to
  /// that call, so a changed policy takes effect immediately.
  Rollout Collect(int num_steps, const Policy& policy, const ActionProbabilities& probs = {});

  Environment& env() { return *env_; }
  const Environment& env() const { return *env_; }
  /// Transitions collected over all calls.
  std::int64_t total_steps() const { return total_steps_; }
  /// Episodes that ended over all calls.
  std::int64_t episodes_finished() const { return episodes_finished_; }
  /// Return and length so far of the episode in progress (0 if none).
  double current_episode_return() const { return episode_return_; }
  int current_episode_length() const { return episode_length_; }

 private:
  std::unique_ptr<Environment> env_;
  Options options_;
  std::mt19937_64 policy_rng_;
  Eigen::VectorXd obs_;
  bool in_episode_ = false;
  bool seeded_ = false;
  double episode_return_ = 0.0;
  int episode_length_ = 0;
  std::int64_t total_steps_ = 0;
  std::int64_t episodes_finished_ = 0;
};

}  // namespace rkhs::envs
