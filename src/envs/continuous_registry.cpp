// The table of continuous-action environments; see continuous_registry.hpp.
#include "rkhs/envs/continuous_registry.hpp"

#include "rkhs/base/error.hpp"
#include "rkhs/envs/pendulum.hpp"

namespace rkhs::envs {

const std::deque<ContinuousEnvironmentEntry>& ContinuousEnvironments() {
  // The built-in continuous environments: a new one adds its entry here.
  static const std::deque<ContinuousEnvironmentEntry> entries = {PendulumEntry()};
  return entries;
}

const ContinuousEnvironmentEntry* FindContinuousEnvironment(const std::string& name) {
  for (const auto& e : ContinuousEnvironments())
    if (e.name == name) return &e;
  return nullptr;
}

std::unique_ptr<rl::ContinuousEnvironment> MakeContinuousEnvironment(
    const std::string& name, const EnvParameters& parameters, int max_episode_steps) {
  const ContinuousEnvironmentEntry* entry = FindContinuousEnvironment(name);
  if (entry == nullptr) {
    std::string known;
    for (const auto& e : ContinuousEnvironments()) known += (known.empty() ? "" : ", ") + e.name;
    throw Error("env = " + name + ": not a continuous-action environment (known: " + known + ")");
  }
  if (max_episode_steps < -1)
    throw Error(FieldValue("max_episode_steps", max_episode_steps) + ": must be >= -1");
  (void)entry->parameters.Values(parameters);  // unknown keys and rules, naming the key
  std::unique_ptr<rl::ContinuousEnvironment> env = entry->make(parameters);
  const int limit = max_episode_steps == -1 ? entry->max_episode_steps : max_episode_steps;
  if (limit > 0) return std::make_unique<rl::ContinuousTimeLimit>(std::move(env), limit);
  return env;
}

}  // namespace rkhs::envs
