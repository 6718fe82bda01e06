// The environment registry: names, backends, option checks and the factory.
#include "rkhs/envs/registry.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/bandit.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {

using rl::Environment;
using rl::TimeLimit;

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

std::unique_ptr<rl::Environment> MakeEnvironment(const std::string& name, const EnvOptions& options) {
  std::string why;
  if (!options.IsValid(name, &why)) throw Error(why);
  std::unique_ptr<rl::Environment> env;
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

}  // namespace rkhs::envs
