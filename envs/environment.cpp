// The environment interface's shared pieces: argument checks, TimeLimit, the registry and
// the rollout collector.
#include "rkhs/environment.hpp"

#include <cmath>
#include <limits>
#include <sstream>

#include "rkhs/acrobot.hpp"
#include "rkhs/bandit.hpp"
#include "rkhs/cartpole.hpp"
#include "rkhs/error.hpp"

namespace rkhs::envs {

int UniformInt(std::mt19937_64& rng, int n) {
  if (n < 1) throw Error(FieldValue("n", n) + ": must be >= 1");
  const std::uint64_t range = static_cast<std::uint64_t>(n);
  // Largest multiple of n representable: draws at or above it are rejected (no modulo bias).
  const std::uint64_t limit =
      std::numeric_limits<std::uint64_t>::max() - std::numeric_limits<std::uint64_t>::max() % range;
  std::uint64_t x = rng();
  while (x >= limit) x = rng();
  return static_cast<int>(x % range);
}

int SampleIndex(const Eigen::Ref<const Eigen::VectorXd>& probs, std::mt19937_64& rng) {
  const double u = Uniform01(rng);
  double cumulative = 0.0;
  const Eigen::Index n = probs.size();
  for (Eigen::Index i = 0; i < n; ++i) {
    cumulative += probs(i);
    if (u < cumulative) return static_cast<int>(i);
  }
  // u fell in the round-off gap above the last cumulative sum: the last positive entry.
  for (Eigen::Index i = n - 1; i >= 0; --i) {
    if (probs(i) > 0.0) return static_cast<int>(i);
  }
  throw Error("probabilities: no positive entry to sample");
}

StepResult Environment::Step(int action) {
  StepResult result;
  result.obs.resize(spec().obs_dim);
  const StepOutcome out = StepInto(action, result.obs);
  result.reward = out.reward;
  result.terminated = out.terminated;
  result.truncated = out.truncated;
  return result;
}

void CheckAction(int action, int num_actions) {
  if (action < 0 || action >= num_actions) {
    std::ostringstream os;
    os << "action = " << action << ": must be in [0, " << num_actions << ")";
    throw Error(os.str());
  }
}

void CheckState(const Eigen::Ref<const Eigen::VectorXd>& state, int dim, const char* field) {
  if (state.size() != dim) {
    std::ostringstream os;
    os << field << " has " << state.size() << " entries: must have " << dim;
    throw Error(os.str());
  }
  for (Eigen::Index i = 0; i < state.size(); ++i) {
    if (!std::isfinite(state(i))) {
      throw Error(FieldValue(std::string(field) + "[" + std::to_string(i) + "]", state(i)) +
                  ": must be finite");
    }
  }
}

// ---- TimeLimit ----------------------------------------------------------------------------------

TimeLimit::TimeLimit(std::unique_ptr<Environment> env, int max_episode_steps)
    : env_(std::move(env)) {
  if (!env_) throw Error("TimeLimit: env is null");
  if (max_episode_steps < 1) {
    throw Error(FieldValue("max_episode_steps", max_episode_steps) + ": must be >= 1");
  }
  spec_ = env_->spec();
  spec_.max_episode_steps = max_episode_steps;
}

Eigen::VectorXd TimeLimit::Reset(std::uint64_t seed) {
  elapsed_ = 0;
  return env_->Reset(seed);
}

Eigen::VectorXd TimeLimit::Reset() {
  elapsed_ = 0;
  return env_->Reset();
}

StepOutcome TimeLimit::StepInto(int action, Eigen::Ref<Eigen::VectorXd> obs) {
  StepOutcome out = env_->StepInto(action, obs);
  ++elapsed_;
  if (elapsed_ >= spec_.max_episode_steps) out.truncated = true;
  return out;
}

void TimeLimit::SetState(const Eigen::Ref<const Eigen::VectorXd>& state) {
  env_->SetState(state);
  elapsed_ = 0;
}

std::unique_ptr<Environment> TimeLimit::Clone() const {
  auto copy = std::make_unique<TimeLimit>(env_->Clone(), spec_.max_episode_steps);
  copy->elapsed_ = elapsed_;
  return copy;
}

// ---- registry ----------------------------------------------------------------------------------

std::vector<std::string> EnvironmentNames() { return {"cartpole", "acrobot", "bandit"}; }

std::vector<std::string> EnvironmentBackends(const std::string& name) {
  if (name == "cartpole" || name == "acrobot") return {"analytic", "box2d"};
  if (name == "bandit") return {"analytic"};
  throw Error("env = " + name + ": unknown (known: cartpole, acrobot, bandit)");
}

bool EnvOptions::IsValid(const std::string& name, std::string* why) const {
  auto fail = [why](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  std::vector<std::string> backends;
  try {
    backends = EnvironmentBackends(name);
  } catch (const Error& e) {
    return fail(e.what());
  }
  bool known_backend = false;
  for (const auto& b : backends) known_backend = known_backend || b == backend;
  if (!known_backend) {
    std::string list;
    for (const auto& b : backends) list += (list.empty() ? "" : ", ") + b;
    return fail("backend = " + backend + ": not a backend of " + name + " (" + list + ")");
  }
  if (max_episode_steps < -1) {
    return fail(FieldValue("max_episode_steps", max_episode_steps) + ": must be >= -1");
  }
  if (substeps < 0) return fail(FieldValue("substeps", substeps) + ": must be >= 0");
  if (velocity_iterations < 0) {
    return fail(FieldValue("velocity_iterations", velocity_iterations) + ": must be >= 0");
  }
  if (position_iterations < -1) {
    return fail(FieldValue("position_iterations", position_iterations) + ": must be >= -1");
  }
  const bool box2d = backend == "box2d";
  if (!box2d && (velocity_iterations != 0 || position_iterations != -1)) {
    return fail("velocity_iterations / position_iterations: only for backend box2d");
  }
  if (!integrator.empty()) {
    if (name == "cartpole") {
      if (box2d) return fail("integrator = " + integrator + ": not for backend box2d");
      if (integrator != "euler" && integrator != "semi-implicit") {
        return fail("integrator = " + integrator + ": must be euler or semi-implicit");
      }
    } else if (name == "acrobot") {
      if (integrator != "rk4") return fail("integrator = " + integrator + ": acrobot uses rk4");
    } else {
      return fail("integrator = " + integrator + ": not for " + name);
    }
  }
  if (!(torque_noise_max >= 0.0) || !std::isfinite(torque_noise_max)) {
    return fail(FieldValue("torque_noise_max", torque_noise_max) + ": must be >= 0");
  }
  if (name != "acrobot" && torque_noise_max != 0.0) {
    return fail("torque_noise_max: only for acrobot");
  }
  if (name == "bandit") {
    if (substeps != 0) return fail("substeps: not for bandit");
  } else if (num_arms != 5 || !arm_probabilities.empty() || arm_seed != 0) {
    return fail("num_arms / arm_probabilities / arm_seed: only for bandit");
  }
  return true;
}

std::unique_ptr<Environment> MakeEnvironment(const std::string& name, const EnvOptions& options) {
  std::string why;
  if (!options.IsValid(name, &why)) throw Error(why);
  std::unique_ptr<Environment> env;
  int default_limit = TimeLimit::kDefaultMaxEpisodeSteps;
  if (name == "cartpole") {
    CartPoleParams params;
    params.float32_observations = options.float32_observations;
    if (options.backend == "analytic") {
      CartPole::Options o;
      o.params = params;
      o.integrator = options.integrator == "semi-implicit" ? CartPole::Integrator::kSemiImplicit
                                                           : CartPole::Integrator::kEuler;
      if (options.substeps > 0) o.substeps = options.substeps;
      env = std::make_unique<CartPole>(o);
    } else {
      CartPoleBox2d::Options o;
      o.params = params;
      if (options.substeps > 0) o.substeps = options.substeps;
      if (options.velocity_iterations > 0) o.velocity_iterations = options.velocity_iterations;
      if (options.position_iterations >= 0) o.position_iterations = options.position_iterations;
      env = std::make_unique<CartPoleBox2d>(o);
    }
  } else if (name == "acrobot") {
    AcrobotParams params;
    params.float32_observations = options.float32_observations;
    params.torque_noise_max = options.torque_noise_max;
    if (options.backend == "analytic") {
      Acrobot::Options o;
      o.params = params;
      if (options.substeps > 0) o.substeps = options.substeps;
      env = std::make_unique<Acrobot>(o);
    } else {
      AcrobotBox2d::Options o;
      o.params = params;
      if (options.substeps > 0) o.substeps = options.substeps;
      if (options.velocity_iterations > 0) o.velocity_iterations = options.velocity_iterations;
      if (options.position_iterations >= 0) o.position_iterations = options.position_iterations;
      env = std::make_unique<AcrobotBox2d>(o);
    }
  } else {
    BernoulliBandit::Options o;
    o.num_arms = options.num_arms;
    o.probabilities = options.arm_probabilities;
    o.probability_seed = options.arm_seed;
    env = std::make_unique<BernoulliBandit>(o);
    default_limit = 0;  // one-step episodes: a time limit would never fire
  }
  const int limit = options.max_episode_steps < 0 ? default_limit : options.max_episode_steps;
  if (limit > 0) return std::make_unique<TimeLimit>(std::move(env), limit);
  return env;
}

// ---- rollouts
// ------------------------------------------------------------------------------------

Policy SamplingPolicy(ActionProbabilities probs) {
  if (!probs) throw Error("SamplingPolicy: probs is empty");
  return [probs = std::move(probs)](const Eigen::VectorXd& obs, std::mt19937_64& rng) {
    return SampleIndex(probs(obs), rng);
  };
}

Policy UniformRandomPolicy(int num_actions) {
  if (num_actions < 1) throw Error(FieldValue("num_actions", num_actions) + ": must be >= 1");
  return [num_actions](const Eigen::VectorXd&, std::mt19937_64& rng) {
    return UniformInt(rng, num_actions);
  };
}

double Rollout::MeanEpisodeReturn() const {
  if (episode_returns.empty()) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0.0;
  for (double r : episode_returns) sum += r;
  return sum / static_cast<double>(episode_returns.size());
}

bool RolloutCollector::Options::IsValid(std::string* /*why*/) const { return true; }

RolloutCollector::RolloutCollector(std::unique_ptr<Environment> env, Options options)
    : env_(std::move(env)), options_(options), policy_rng_(MakeGenerator(options.seed, 1)) {
  if (!env_) throw Error("RolloutCollector: env is null");
  std::string why;
  if (!options_.IsValid(&why)) throw Error(why);
}

Rollout RolloutCollector::Collect(int num_steps, const Policy& policy,
                                  const ActionProbabilities& probs) {
  if (num_steps < 1) throw Error(FieldValue("num_steps", num_steps) + ": must be >= 1");
  if (!policy) throw Error("RolloutCollector::Collect: policy is empty");
  const EnvSpec& spec = env_->spec();
  const int d = spec.obs_dim;
  const int num_actions = spec.num_actions;

  Rollout out;
  Transitions& data = out.data;
  data.num_actions = num_actions;
  data.states.resize(num_steps, d);
  data.actions.resize(num_steps);
  data.rewards.resize(num_steps);
  data.next_states.resize(num_steps, d);
  data.done.resize(num_steps);
  if (options_.record_next_actions) data.next_actions.resize(num_steps);
  if (probs) data.next_action_probs.resize(num_steps, num_actions);
  out.truncated.resize(num_steps);

  auto draw = [&](const Eigen::VectorXd& obs) {
    const int a = policy(obs, policy_rng_);
    if (a < 0 || a >= num_actions) {
      throw Error("policy returned " + FieldValue("action", a) + ": must be in [0, " +
                  std::to_string(num_actions) + ")");
    }
    return a;
  };
  auto start_episode = [&] {
    obs_ = seeded_ ? env_->Reset() : env_->Reset(options_.seed);
    seeded_ = true;
    in_episode_ = true;
    episode_return_ = 0.0;
    episode_length_ = 0;
  };

  if (!options_.continue_episodes) in_episode_ = false;
  if (!in_episode_) start_episode();
  int action = draw(obs_);
  Eigen::VectorXd next_obs(d);
  for (int i = 0; i < num_steps; ++i) {
    const StepOutcome step = env_->StepInto(action, next_obs);
    data.states.row(i) = obs_.transpose();
    data.actions(i) = action;
    data.rewards(i) = step.reward;
    data.next_states.row(i) = next_obs.transpose();
    data.done(i) = step.terminated ? 1.0 : 0.0;
    out.truncated(i) = step.truncated && !step.terminated ? 1 : 0;
    if (probs) {
      const Eigen::VectorXd p = probs(next_obs);
      if (p.size() != num_actions) {
        throw Error("action probabilities have " + std::to_string(p.size()) +
                    " entries: must have num_actions = " + std::to_string(num_actions));
      }
      if (!(p.minCoeff() >= 0.0) || std::abs(p.sum() - 1.0) > 1e-9) {
        throw Error(FieldValue("action probabilities sum", p.sum()) +
                    ": must be non-negative and sum to 1 within 1e-9");
      }
      data.next_action_probs.row(i) = p.transpose();
    }
    int next_action = -1;
    if (options_.record_next_actions) {
      next_action = draw(next_obs);
      data.next_actions(i) = next_action;
    }
    episode_return_ += step.reward;
    ++episode_length_;
    ++total_steps_;
    if (step.terminated || step.truncated) {
      out.episode_returns.push_back(episode_return_);
      out.episode_lengths.push_back(episode_length_);
      ++episodes_finished_;
      start_episode();
      if (i + 1 < num_steps) action = draw(obs_);
    } else {
      obs_ = next_obs;
      if (i + 1 < num_steps) action = next_action >= 0 ? next_action : draw(obs_);
    }
  }
  return out;
}

}  // namespace rkhs::envs
