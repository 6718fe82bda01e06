// The environment registry: the table of entries, the EnvOptions schema, option checks and the
// factory. Nothing here names a concrete environment except the one list in Environments().
#include "rkhs/envs/registry.hpp"

#include "internal.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/limits.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {

namespace {

// "a, b, c".
std::string JoinComma(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& item : items) out += (out.empty() ? "" : ", ") + item;
  return out;
}

bool Applies(const EnvBackend& backend, const std::string& key) {
  if (key == "backend" || key == "max_episode_steps") return true;
  for (const auto& k : backend.keys) {
    if (k == key) return true;
  }
  return false;
}

// The checks that need no environment: name, backend, field rules, keys that do not apply.
// Returns "" or the first problem.
std::string CheckWithoutBuilding(const std::string& name, const EnvOptions& options) {
  const EnvironmentEntry* entry = nullptr;
  for (const auto& e : Environments()) {
    if (e.name == name) entry = &e;
  }
  if (entry == nullptr)
    return "env = " + name + ": unknown (known: " + JoinComma(EnvironmentNames()) + ")";
  const EnvBackend* backend = nullptr;
  for (const auto& b : entry->backends) {
    if (b.name == options.backend) backend = &b;
  }
  if (backend == nullptr) {
    return "backend = " + options.backend + ": not a backend of " + name + " (" +
           JoinComma(EnvironmentBackends(name)) + ")";
  }
  const auto& schema = EnvOptions::Schema();
  std::string why;
  if (!schema.Validate(options, &why)) return why;
  const EnvOptions defaults;
  for (const std::string& key : schema.Keys()) {
    if (Applies(*backend, key)) continue;
    const std::string value = schema.Get(options, key);
    if (value != schema.Get(defaults, key)) {
      std::vector<std::string> keys = {"backend", "max_episode_steps"};
      keys.insert(keys.end(), backend->keys.begin(), backend->keys.end());
      return key + " = " + value + ": not a parameter of " + name + " with backend " +
             backend->name + " (its parameters: " + JoinComma(keys) + ")";
    }
  }
  return {};
}

}  // namespace

// ---- the table
// -----------------------------------------------------------------------------------

const std::vector<EnvironmentEntry>& Environments() {
  // A new environment adds its entry here (and its sources to src/CMakeLists.txt).
  static const std::vector<EnvironmentEntry> entries = {
      internal::CartPoleEntry(), internal::AcrobotEntry(), internal::BanditEntry()};
  return entries;
}

const EnvironmentEntry& FindEnvironment(const std::string& name) {
  for (const auto& e : Environments()) {
    if (e.name == name) return e;
  }
  throw Error("env = " + name + ": unknown (known: " + JoinComma(EnvironmentNames()) + ")");
}

const EnvBackend& FindBackend(const std::string& name, const std::string& backend) {
  const EnvironmentEntry& entry = FindEnvironment(name);
  for (const auto& b : entry.backends) {
    if (b.name == backend) return b;
  }
  throw Error("backend = " + backend + ": not a backend of " + name + " (" +
              JoinComma(EnvironmentBackends(name)) + ")");
}

std::vector<std::string> EnvironmentNames() {
  std::vector<std::string> names;
  for (const auto& e : Environments()) names.push_back(e.name);
  return names;
}

std::vector<std::string> EnvironmentBackends(const std::string& name) {
  std::vector<std::string> names;
  for (const auto& b : FindEnvironment(name).backends) names.push_back(b.name);
  return names;
}

std::vector<base::FieldInfo> EnvironmentParameters(const std::string& name,
                                                   const std::string& backend) {
  const EnvBackend& b = FindBackend(name, backend);
  std::vector<base::FieldInfo> fields;
  for (const auto& field : EnvOptions::Schema().Fields()) {
    if (Applies(b, field.key)) fields.push_back(field);
  }
  return fields;
}

// ---- options
// -------------------------------------------------------------------------------------

const base::OptionSchema<EnvOptions>& EnvOptions::Schema() {
  using O = EnvOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("backend", &O::backend,
               "physics: analytic (Gymnasium's equations) or box2d (Box2D 2.4)")
          .Add("max_episode_steps", &O::max_episode_steps,
               "TimeLimit length: -1 the registered default, 0 none (the raw environment)",
               base::InRange(-1, limits::kEpisodeSteps))
          .Add("substeps", &O::substeps,
               "integration sub-steps per decision step; 0 the backend's default",
               base::InRange(0, limits::kSubsteps))
          .Add("integrator", &O::integrator,
               "analytic integrator (cartpole: euler or semi-implicit; acrobot: rk4); empty the "
               "default")
          .Add("velocity_iterations", &O::velocity_iterations,
               "box2d velocity solver iterations per b2World::Step; 0 the default",
               base::InRange(0, limits::kSolverIterations))
          .Add("position_iterations", &O::position_iterations,
               "box2d position solver iterations per b2World::Step; -1 the default",
               base::InRange(-1, limits::kSolverIterations))
          .Add("float32_observations", &O::float32_observations,
               "round observations to float32 as Gymnasium does (the state stays float64)")
          .Add("torque_noise_max", &O::torque_noise_max,
               "[N m] uniform noise U(-n, n) added to every torque", base::FiniteAtLeast(0.0))
          .Add("num_arms", &O::num_arms, "number of arms", base::InRange(2, limits::kArms))
          .Add("arm_probabilities", &O::arm_probabilities,
               "success probability of each arm, in [0, 1]; empty: drawn U[0, 1) from arm_seed",
               base::Rule<std::vector<double>>(
                   [](const std::vector<double>& p) {
                     for (std::size_t k = 0; k < p.size(); ++k)
                       if (!(p[k] >= 0.0 && p[k] <= 1.0))
                         return FieldValue("entry " + std::to_string(k), p[k]) +
                                " must be in [0, 1]";
                     return std::string();
                   },
                   "entries in [0, 1]"))
          .Add("arm_seed", &O::arm_seed,
               "seed of the arm probabilities' draw (independent of the reward stream)");
  return schema;
}

bool EnvOptions::IsValid(const std::string& name, std::string* why) const {
  const std::string problem = CheckWithoutBuilding(name, *this);
  if (!problem.empty()) return internal::Fail(why, problem);
  try {
    (void)FindBackend(name, backend).make(*this);
  } catch (const Error& e) {
    return internal::Fail(why, e.what());
  }
  return true;
}

// ---- the factory
// ---------------------------------------------------------------------------------

std::unique_ptr<rl::Environment> MakeEnvironment(const std::string& name,
                                                 const EnvOptions& options) {
  const std::string problem = CheckWithoutBuilding(name, options);
  if (!problem.empty()) throw Error(problem);
  const EnvironmentEntry& entry = FindEnvironment(name);
  std::unique_ptr<rl::Environment> env = FindBackend(name, options.backend).make(options);
  const int limit =
      options.max_episode_steps < 0 ? entry.max_episode_steps : options.max_episode_steps;
  if (limit > 0) return std::make_unique<rl::TimeLimit>(std::move(env), limit);
  return env;
}

}  // namespace rkhs::envs
