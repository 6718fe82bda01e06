// The one writer of an environment's spec as JSON (spec_json.hpp).
#include "rkhs/envs/spec_json.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "rkhs/base/options.hpp"
#include "rkhs/envs/continuous_registry.hpp"

namespace rkhs::envs {

namespace {

nlohmann::json Bounds(const Eigen::VectorXd& v) {
  nlohmann::json j = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (std::isfinite(v(i))) {
      j.push_back(v(i));
    } else {
      j.push_back(v(i) > 0 ? "inf" : "-inf");
    }
  }
  return j;
}

// A parameter's canonical text as a JSON value of its kind.
nlohmann::json Typed(base::ValueKind kind, const std::string& text) {
  switch (kind) {
    case base::ValueKind::kInteger:
      if (!text.empty() && text[0] == '-') return std::stoll(text);
      return std::stoull(text);
    case base::ValueKind::kBool:
      return text == "true";
    case base::ValueKind::kReal: {
      const double x = base::internal::ValueCodec<double>::Parse("value", text);
      if (std::isfinite(x)) return x;
      return text;  // "inf", "-inf", "nan": JSON has no such numbers
    }
    case base::ValueKind::kRealList: {
      nlohmann::json a = nlohmann::json::array();
      for (double x : base::internal::ValueCodec<std::vector<double>>::Parse("value", text))
        a.push_back(x);
      return a;
    }
    case base::ValueKind::kText:
    case base::ValueKind::kChoice:
      return text;
  }
  return text;
}

}  // namespace

std::string EnvSpecJson(const std::string& name, const EnvOptions& options,
                        const rl::EnvSpec& spec) {
  const EnvironmentEntry& entry = FindEnvironment(name);
  const EnvBackend& backend = FindBackend(name, options.backend);
  nlohmann::json j;
  j["name"] = entry.name;
  j["description"] = entry.description;
  j["backend"] = backend.name;
  j["backend_description"] = backend.description;
  j["obs_dim"] = spec.obs_dim;
  j["obs_low"] = Bounds(spec.obs_low);
  j["obs_high"] = Bounds(spec.obs_high);
  j["num_actions"] = spec.num_actions;
  j["state_dim"] = spec.state_dim;
  j["state_names"] = spec.state_names;
  j["dt"] = spec.dt;
  j["max_episode_steps"] = spec.max_episode_steps;
  j["reward_threshold"] =
      spec.reward_threshold ? nlohmann::json(*spec.reward_threshold) : nlohmann::json();
  j["optimal_action"] =
      spec.optimal_action ? nlohmann::json(*spec.optimal_action) : nlohmann::json();
  nlohmann::json parameters = nlohmann::json::object();
  for (const auto& [key, text] : ParameterValues(name, options)) {
    parameters[key] = Typed(entry.parameters.Find(key)->kind, text);
  }
  j["parameters"] = parameters;
  return j.dump();
}

std::string EnvSpecJson(const std::string& name, const EnvOptions& options) {
  const auto env = MakeEnvironment(name, options);
  return EnvSpecJson(name, options, env->spec());
}

std::string ContinuousEnvSpecJson(const std::string& name, const EnvParameters& parameters,
                                  int max_episode_steps) {
  const auto env = MakeContinuousEnvironment(name, parameters, max_episode_steps);
  const ContinuousEnvironmentEntry& entry = *FindContinuousEnvironment(name);
  const rl::ContinuousEnvSpec& spec = env->spec();
  nlohmann::json j;
  j["name"] = entry.name;
  j["description"] = entry.description;
  j["backend"] = entry.backend;
  j["backend_description"] = entry.backend_description;
  j["obs_dim"] = spec.obs_dim;
  j["obs_low"] = Bounds(spec.obs_low);
  j["obs_high"] = Bounds(spec.obs_high);
  j["action_dim"] = spec.action_dim;
  j["action_low"] = Bounds(spec.action_low);
  j["action_high"] = Bounds(spec.action_high);
  j["state_dim"] = spec.state_dim;
  j["state_names"] = spec.state_names;
  j["dt"] = spec.dt;
  j["max_episode_steps"] = spec.max_episode_steps;
  j["reward_threshold"] =
      spec.reward_threshold ? nlohmann::json(*spec.reward_threshold) : nlohmann::json();
  nlohmann::json values = nlohmann::json::object();
  for (const auto& [key, text] : entry.parameters.Values(parameters))
    values[key] = Typed(entry.parameters.Find(key)->kind, text);
  j["parameters"] = values;
  return j.dump();
}

}  // namespace rkhs::envs
