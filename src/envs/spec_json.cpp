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

namespace {

// The keys every environment's spec has, in order: names and descriptions, the observation box,
// the state, the time step, the episode limit and the threshold (the discrete and continuous
// specs share these fields).
template <class Spec>
nlohmann::json CommonSpecJson(const std::string& name, const std::string& description,
                              const std::string& backend, const std::string& backend_description,
                              const Spec& spec) {
  nlohmann::json j;
  j["name"] = name;
  j["description"] = description;
  j["backend"] = backend;
  j["backend_description"] = backend_description;
  j["obs_dim"] = spec.obs_dim;
  j["obs_low"] = Bounds(spec.obs_low);
  j["obs_high"] = Bounds(spec.obs_high);
  return j;
}

template <class Spec>
void AddStateAndEpisode(const Spec& spec, nlohmann::json& j) {
  j["state_dim"] = spec.state_dim;
  j["state_names"] = spec.state_names;
  j["dt"] = spec.dt;
  j["max_episode_steps"] = spec.max_episode_steps;
  j["reward_threshold"] =
      spec.reward_threshold ? nlohmann::json(*spec.reward_threshold) : nlohmann::json();
}

// The parameters' values typed as their schema kinds, as a JSON object.
nlohmann::json TypedParameters(const EnvParameterSchema& schema,
                               const std::vector<std::pair<std::string, std::string>>& values) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [key, text] : values) out[key] = Typed(schema.Find(key)->kind, text);
  return out;
}

}  // namespace

std::string EnvSpecJson(const std::string& name, const EnvOptions& options,
                        const rl::EnvSpec& spec) {
  const EnvironmentEntry& entry = FindEnvironment(name);
  const EnvBackend& backend = FindBackend(name, options.backend);
  nlohmann::json j =
      CommonSpecJson(entry.name, entry.description, backend.name, backend.description, spec);
  j["num_actions"] = spec.num_actions;
  AddStateAndEpisode(spec, j);
  j["optimal_action"] =
      spec.optimal_action ? nlohmann::json(*spec.optimal_action) : nlohmann::json();
  j["parameters"] = TypedParameters(entry.parameters, ParameterValues(name, options));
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
  nlohmann::json j =
      CommonSpecJson(entry.name, entry.description, entry.backend, entry.backend_description, spec);
  j["action_dim"] = spec.action_dim;
  j["action_low"] = Bounds(spec.action_low);
  j["action_high"] = Bounds(spec.action_high);
  AddStateAndEpisode(spec, j);
  j["parameters"] = TypedParameters(entry.parameters, entry.parameters.Values(parameters));
  return j.dump();
}

}  // namespace rkhs::envs
