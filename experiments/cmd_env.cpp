// `rkhs env trace` (INTERFACES.md: step an environment from a given state, CSV with 17
// significant digits) and `rkhs env info` (spaces, time step, limits and constants as JSON).
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/bandit.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/base/error.hpp"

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

std::string G17(double v) {
  char buffer[40];
  std::snprintf(buffer, sizeof(buffer), "%.17g", v);
  return buffer;
}

struct TraceArgs {
  std::string env, backend = "analytic", state, actions, integrator;
  int substeps = 0;
};

int RunTrace(const TraceArgs& args) {
  if (args.env != "cartpole" && args.env != "acrobot") {
    throw Error("--env = " + args.env + ": must be cartpole or acrobot");
  }
  EnvOptions options;
  options.backend = args.backend;
  options.substeps = args.substeps;
  options.integrator = args.integrator;
  if (args.substeps < 0) throw Error(FieldValue("--substeps", args.substeps) + ": must be >= 0");
  std::string why;
  if (!options.IsValid(args.env, &why)) throw Error(why);
  std::unique_ptr<rl::Environment> env = envs::MakeEnvironment(args.env, options);
  const rl::EnvSpec& spec = env->spec();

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

  // CartPole's observation is its state, so it has no observation columns; Acrobot has obs0..5.
  const bool obs_columns = args.env == "acrobot";
  std::string out = "step,action";
  for (const auto& name : spec.state_names) out += "," + name;
  if (obs_columns) {
    for (int k = 0; k < spec.obs_dim; ++k) out += ",obs" + std::to_string(k);
  }
  out += ",reward,terminated,truncated\n";
  auto row = [&](int step, int action, const Eigen::VectorXd& s, const Eigen::VectorXd& obs,
                 double reward, bool terminated, bool truncated) {
    out += std::to_string(step) + "," + std::to_string(action);
    for (Eigen::Index i = 0; i < s.size(); ++i) out += "," + G17(s(i));
    if (obs_columns) {
      for (Eigen::Index i = 0; i < obs.size(); ++i) out += "," + G17(obs(i));
    }
    out +=
        "," + G17(reward) + "," + (terminated ? "1" : "0") + "," + (truncated ? "1" : "0") + "\n";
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
  return 0;
}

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

nlohmann::json Info(const std::string& name, const std::string& backend) {
  EnvOptions options;
  options.backend = backend;
  const auto env = envs::MakeEnvironment(name, options);
  const rl::EnvSpec& spec = env->spec();
  nlohmann::json j;
  j["env"] = name;
  j["backend"] = backend;
  j["obs_dim"] = spec.obs_dim;
  j["obs_low"] = Bounds(spec.obs_low);
  j["obs_high"] = Bounds(spec.obs_high);
  j["num_actions"] = spec.num_actions;
  j["state"] = spec.state_names;
  j["dt"] = spec.dt;
  j["max_episode_steps"] = spec.max_episode_steps;
  j["reward_threshold"] =
      spec.reward_threshold ? nlohmann::json(*spec.reward_threshold) : nlohmann::json();
  nlohmann::json c;
  if (name == "cartpole") {
    const envs::CartPoleParams p;
    c = {{"gravity", p.gravity},         {"masscart", p.masscart},
         {"masspole", p.masspole},       {"length_half_pole", p.length},
         {"force_mag", p.force_mag},     {"tau", p.tau},
         {"x_threshold", p.x_threshold}, {"theta_threshold_radians", p.theta_threshold_radians},
         {"reset_low", p.reset_low},     {"reset_high", p.reset_high}};
    if (backend == "analytic") {
      c["integrator"] = "euler (or semi-implicit)";
      c["substeps"] = 1;
    } else {
      const envs::CartPoleBox2d::Options o;
      c["substeps"] = o.substeps;
      c["velocity_iterations"] = o.velocity_iterations;
      c["position_iterations"] = o.position_iterations;
    }
  } else if (name == "acrobot") {
    const envs::AcrobotParams p;
    c = {{"link_length_1", p.link_length_1},
         {"link_length_2", p.link_length_2},
         {"link_mass_1", p.link_mass_1},
         {"link_mass_2", p.link_mass_2},
         {"link_com_pos_1", p.link_com_pos_1},
         {"link_com_pos_2", p.link_com_pos_2},
         {"link_moi", p.link_moi},
         {"gravity", p.gravity},
         {"max_vel_1", p.max_vel_1},
         {"max_vel_2", p.max_vel_2},
         {"dt", p.dt},
         {"torque_noise_max", p.torque_noise_max},
         {"dynamics", p.book_dynamics ? "book" : "nips"},
         {"reset_low", p.reset_low},
         {"reset_high", p.reset_high}};
    if (backend == "analytic") {
      c["integrator"] = "rk4";
      c["substeps"] = 1;
    } else {
      const envs::AcrobotBox2d::Options o;
      c["substeps"] = o.substeps;
      c["velocity_iterations"] = o.velocity_iterations;
      c["position_iterations"] = o.position_iterations;
    }
  } else {
    const envs::BernoulliBandit bandit;
    c["num_arms"] = bandit.probabilities().size();
    c["probabilities_arm_seed_0"] =
        std::vector<double>(bandit.probabilities().data(),
                            bandit.probabilities().data() + bandit.probabilities().size());
    c["optimal_arm"] = bandit.optimal_arm();
  }
  j["constants"] = c;
  return j;
}

void InstallEnv(CLI::App& app) {
  CLI::App* env = app.add_subcommand("env", "Inspect and step the environments.");
  env->require_subcommand(1);

  auto trace = std::make_shared<TraceArgs>();
  CLI::App* t = env->add_subcommand(
      "trace", "Step an environment from a given state; CSV (17 significant digits) to stdout.");
  t->add_option("--env", trace->env, "cartpole|acrobot")->required();
  t->add_option("--backend", trace->backend, "analytic|box2d")->capture_default_str();
  t->add_option("--state", trace->state,
                "initial state, comma-separated (CartPole x,x_dot,theta,theta_dot; Acrobot "
                "theta1,theta2,dtheta1,dtheta2); write --state=v1,... for negative values")
      ->required();
  t->add_option("--actions", trace->actions, "actions a1,a2,... (0-based)")->required();
  t->add_option("--substeps", trace->substeps, "integration sub-steps (0: backend default)")
      ->capture_default_str();
  t->add_option("--integrator", trace->integrator,
                "CartPole analytic: euler|semi-implicit (default euler)");
  t->callback([trace] { RunTrace(*trace); });

  auto info_env = std::make_shared<std::string>();
  auto info_backend = std::make_shared<std::string>();
  CLI::App* i = env->add_subcommand(
      "info", "Print the observation/action spaces, time step, limits and constants as JSON.");
  i->add_option("--env", *info_env, "cartpole|acrobot|bandit (default: all)");
  i->add_option("--backend", *info_backend, "analytic|box2d (default: all)");
  i->callback([info_env, info_backend] {
    nlohmann::json all = nlohmann::json::array();
    const std::vector<std::string> names =
        info_env->empty() ? envs::EnvironmentNames() : std::vector<std::string>{*info_env};
    for (const auto& name : names) {
      const std::vector<std::string> backends = envs::EnvironmentBackends(name);
      bool any = false;
      for (const auto& b : backends) {
        if (!info_backend->empty() && b != *info_backend) continue;
        all.push_back(Info(name, b));
        any = true;
      }
      if (!any) throw Error("--backend = " + *info_backend + ": not a backend of " + name);
    }
    std::cout << (all.size() == 1 ? all[0].dump(2) : all.dump(2)) << "\n";
  });
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallEnv);

}  // namespace rkhs::cli
