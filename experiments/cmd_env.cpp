// `rkhs env trace` (docs/interfaces.md: step an environment from a given state, CSV with 17
// significant digits) and `rkhs env info` (the environment's spec as envs::EnvSpecJson writes
// it, with the backend's constants and the parameters' descriptions, as JSON). Both read the
// environment registry (rkhs/envs/registry.hpp) and name no environment.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/continuous_registry.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/envs/spec_json.hpp"
#include "rkhs/experiments/option_json.hpp"
#include "rkhs/rl/environment.hpp"

namespace rkhs::cli {
namespace {

using envs::EnvOptions;

// Splits "a,b,c" (no empty items) for the option `field`.
std::vector<std::string> SplitList(const std::string& text, const std::string& field) {
  std::vector<std::string> items;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, ',')) {
    if (item.empty()) throw Error(field + " = '" + text + "': empty item");
    items.push_back(item);
  }
  if (items.empty()) throw Error(field + " = '" + text + "': empty list");
  return items;
}

double ParseDouble(const std::string& text, const std::string& field) {
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || !std::isfinite(v)) {
    throw Error(field + " = '" + text + "': not a finite number");
  }
  return v;
}

int ParseInt(const std::string& text, const std::string& field) {
  std::size_t used = 0;
  long v = 0;
  try {
    v = std::stol(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || v < -1000000 || v > 1000000) {
    throw Error(field + " = '" + text + "': not an integer");
  }
  return static_cast<int>(v);
}

struct TraceArgs {
  std::string env, backend = "analytic", state, actions, integrator;
  int substeps = 0;
};

void RunTrace(const TraceArgs& args) {
  EnvOptions options;
  options.Set("backend", args.backend);
  if (args.substeps != 0) options.Set("substeps", args.substeps);
  if (!args.integrator.empty()) options.Set("integrator", args.integrator);
  std::string why;
  // The schema's message names the [env] key; on this command line it is a flag.
  if (!options.IsValid(args.env, &why)) {
    for (const char* flag : {"substeps", "integrator", "backend"})
      if (why.rfind(std::string(flag) + " ", 0) == 0) throw Error("--" + why);
    throw Error(why);
  }
  std::unique_ptr<rl::Environment> env = envs::MakeEnvironment(args.env, options);
  const rl::EnvSpec& spec = env->spec();
  if (spec.state_dim == 0) throw Error("--env = " + args.env + ": has no state to trace");

  const std::vector<std::string> state_items = SplitList(args.state, "--state");
  if (static_cast<int>(state_items.size()) != spec.state_dim) {
    throw Error("--state has " + std::to_string(state_items.size()) + " values: " + args.env +
                " needs " + std::to_string(spec.state_dim));
  }
  Eigen::VectorXd state(spec.state_dim);
  for (int i = 0; i < spec.state_dim; ++i) {
    state(i) =
        ParseDouble(state_items[static_cast<std::size_t>(i)], "--state[" + std::to_string(i) + "]");
  }
  std::vector<int> actions;
  const std::vector<std::string> action_items = SplitList(args.actions, "--actions");
  for (std::size_t i = 0; i < action_items.size(); ++i) {
    const int a = ParseInt(action_items[i], "--actions[" + std::to_string(i) + "]");
    if (a < 0 || a >= spec.num_actions) {
      throw Error("--actions[" + std::to_string(i) + "] = " + std::to_string(a) +
                  ": must be in [0, " + std::to_string(spec.num_actions) + ")");
    }
    actions.push_back(a);
  }

  // An observation that is the state (CartPole) has no columns of its own; others (Acrobot's
  // obs0..5) have.
  const bool obs_columns = !spec.observation_is_state;
  std::string out = "step,action";
  for (const auto& name : spec.state_names) out += "," + name;
  if (obs_columns) {
    for (int k = 0; k < spec.obs_dim; ++k) out += ",obs" + std::to_string(k);
  }
  out += ",reward,terminated,truncated\n";
  auto row = [&](int step, int action, const Eigen::VectorXd& s, const Eigen::VectorXd& obs,
                 double reward, bool terminated, bool truncated) {
    out += std::to_string(step) + "," + std::to_string(action);
    for (Eigen::Index i = 0; i < s.size(); ++i) out += "," + base::FormatReal(s(i));
    if (obs_columns) {
      for (Eigen::Index i = 0; i < obs.size(); ++i) out += "," + base::FormatReal(obs(i));
    }
    out += "," + base::FormatReal(reward) + "," + (terminated ? "1" : "0") + "," +
           (truncated ? "1" : "0") + "\n";
  };
  env->SetState(state);
  row(0, -1, state, env->Observation(), 0.0, false, false);
  for (std::size_t t = 0; t < actions.size(); ++t) {
    const rl::StepResult r = env->Step(actions[t]);
    row(static_cast<int>(t) + 1, actions[t], env->state(), r.obs, r.reward, r.terminated,
        r.truncated);
    if (r.terminated) break;  // stepping stops after a terminal step
  }
  std::cout << out;
}

// The environment's spec (EnvSpecJson, the one writer: the keys Python's spec dict has), and
// what only `env info` adds: the backend's constants and the parameters' descriptions and
// accepted values (their defaults are the spec's "parameters").
nlohmann::json Info(const envs::EnvironmentEntry& entry, const envs::EnvBackend& backend) {
  EnvOptions options;
  options.backend = backend.name;
  nlohmann::json j = nlohmann::json::parse(envs::EnvSpecJson(entry.name, options));
  nlohmann::json constants = nlohmann::json::object();
  nlohmann::json constant_descriptions = nlohmann::json::object();
  for (const envs::EnvConstant& c : backend.constants()) {
    constants[c.key] = experiments::TypedValue(c.kind, c.key, c.text);
    constant_descriptions[c.key] = c.description;
  }
  j["constants"] = constants;
  j["constant_descriptions"] = constant_descriptions;
  // The [env] keys of a config that apply to this backend.
  std::vector<base::FieldInfo> fields = EnvOptions::Schema().Fields();
  for (const base::FieldInfo& f : envs::EnvironmentParameters(entry.name, backend.name))
    fields.push_back(f);
  nlohmann::json descriptions = nlohmann::json::object();
  for (const base::FieldInfo& f : fields) {
    descriptions[f.key] = {{"description", f.description}};
    if (!f.bounds.empty()) descriptions[f.key]["accepted"] = f.bounds;
  }
  j["parameter_descriptions"] = descriptions;
  return j;
}

// A continuous-action environment's spec and its parameters' descriptions.
nlohmann::json ContinuousInfo(const envs::ContinuousEnvironmentEntry& entry) {
  nlohmann::json j = nlohmann::json::parse(envs::ContinuousEnvSpecJson(entry.name));
  j["action_space"] = "box";
  nlohmann::json descriptions = nlohmann::json::object();
  descriptions["max_episode_steps"] = {
      {"description", "time limit (-1: the registered default, 0: none)"}};
  for (const base::FieldInfo& f : entry.parameters.Fields()) {
    descriptions[f.key] = {{"description", f.description}};
    if (!f.bounds.empty()) descriptions[f.key]["accepted"] = f.bounds;
  }
  j["parameter_descriptions"] = descriptions;
  return j;
}

// "a|b|c".
std::string Alternatives(const std::vector<std::string>& names) {
  std::string out;
  for (const auto& n : names) out += (out.empty() ? "" : "|") + n;
  return out;
}

// The environments that have a state to trace, and every backend name.
std::string TraceableNames() {
  std::vector<std::string> names;
  for (const auto& e : envs::Environments()) {
    if (envs::MakeEnvironment(e.name)->spec().state_dim > 0) names.push_back(e.name);
  }
  return Alternatives(names);
}
std::string AllBackends() {
  std::vector<std::string> names;
  for (const auto& e : envs::Environments()) {
    for (const auto& b : e.backends) {
      if (std::find(names.begin(), names.end(), b.name) == names.end()) names.push_back(b.name);
    }
  }
  return Alternatives(names);
}

void InstallEnv(CLI::App& app) {
  CLI::App* env = app.add_subcommand("env", "Inspect and step the environments.");
  env->require_subcommand(1);

  const auto [t, trace] =
      AddCommand(env, "trace", RunTrace,
                 "Step an environment from a given state; CSV (17 significant digits) to stdout.");
  t->add_option("--env", trace->env, TraceableNames())->required();
  t->add_option("--backend", trace->backend, AllBackends())->capture_default_str();
  t->add_option("--state", trace->state,
                "initial state, comma-separated (CartPole x,x_dot,theta,theta_dot; Acrobot "
                "theta1,theta2,dtheta1,dtheta2); write --state=v1,... for negative values")
      ->required();
  t->add_option("--actions", trace->actions, "actions a1,a2,... (0-based)")->required();
  t->add_option("--substeps", trace->substeps, "integration sub-steps (0: backend default)")
      ->capture_default_str();
  t->add_option("--integrator", trace->integrator,
                "CartPole analytic: euler|semi-implicit (default euler)");

  auto info_env = std::make_shared<std::string>();
  auto info_backend = std::make_shared<std::string>();
  CLI::App* i = env->add_subcommand(
      "info", "Print the observation/action spaces, time step, limits and constants as JSON.");
  std::vector<std::string> info_names = envs::EnvironmentNames();
  for (const auto& e : envs::ContinuousEnvironments()) info_names.push_back(e.name);
  i->add_option("--env", *info_env, Alternatives(info_names) + " (default: all)");
  i->add_option("--backend", *info_backend, AllBackends() + " (default: all)");
  i->callback([info_env, info_backend] {
    nlohmann::json all = nlohmann::json::array();
    const bool continuous_only =
        !info_env->empty() && envs::FindContinuousEnvironment(*info_env) != nullptr;
    if (!info_env->empty() && !continuous_only)
      (void)envs::FindEnvironment(*info_env);  // unknown: a clear error
    for (const envs::EnvironmentEntry& entry : envs::Environments()) {
      if (continuous_only) break;
      if (!info_env->empty() && entry.name != *info_env) continue;
      bool any = false;
      for (const envs::EnvBackend& b : entry.backends) {
        if (!info_backend->empty() && b.name != *info_backend) continue;
        all.push_back(Info(entry, b));
        any = true;
      }
      if (!any) throw Error("--backend = " + *info_backend + ": not a backend of " + entry.name);
    }
    for (const envs::ContinuousEnvironmentEntry& entry : envs::ContinuousEnvironments()) {
      if (!info_env->empty() && entry.name != *info_env) continue;
      if (!info_backend->empty() && entry.backend != *info_backend) {
        if (continuous_only)
          throw Error("--backend = " + *info_backend + ": not a backend of " + entry.name);
        continue;
      }
      all.push_back(ContinuousInfo(entry));
    }
    std::cout << (all.size() == 1 ? all[0].dump(2) : all.dump(2)) << "\n";
  });

  CLI::App* l = env->add_subcommand(
      "list", "List every environment: name, action space, backends and description.");
  l->callback([] {
    for (const envs::EnvironmentEntry& entry : envs::Environments()) {
      std::string backends;
      for (const auto& b : entry.backends) backends += (backends.empty() ? "" : ",") + b.name;
      std::cout << entry.name << "\tdiscrete\t" << backends << "\t" << entry.description << "\n";
    }
    for (const envs::ContinuousEnvironmentEntry& entry : envs::ContinuousEnvironments())
      std::cout << entry.name << "\tcontinuous\t" << entry.backend << "\t" << entry.description
                << "\n";
  });
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallEnv);

}  // namespace rkhs::cli
