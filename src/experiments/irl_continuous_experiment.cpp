// The irl-continuous experiment kind: TOML config <-> IrlContinuousOptions, one IRL run.
#include "rkhs/experiments/irl_continuous_experiment.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "config_fields.hpp"
#include "env_config.hpp"
#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/policy/training_callbacks.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

const base::OptionSchema<IrlContinuousOptions>& IrlContinuousOptions::Schema() {
  using O = IrlContinuousOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Nest("", &O::ppo, policy::RkhsPpo::Options::Schema())
          .Nest("", &O::irl, irl::ContinuousIrlOptions::Schema())
          .Nest("reward_kernel", &O::reward_kernel, kernels::KernelParams::Schema())
          .Add("demos.path", &O::demos_path,
               "demonstrations: a transitions CSV written by `rkhs irl demos` (with its .json)")
          .Add("demos.episodes", &O::demos_episodes,
               "use the first N episodes of the file (0: all)", base::InRange(0, 1'000'000));
  return schema;
}

std::string DemosSidecarPath(const std::string& csv_path) { return csv_path + ".json"; }

void WriteDemos(const std::string& csv_path, const irl::Demonstrations& demos,
                const std::string& description, nlohmann::json info) {
  char ret[64];
  std::snprintf(ret, sizeof ret, "expert_return = %.17g", demos.MeanReturn());
  base::WriteTransitionsCsv(csv_path, demos.data, description + "\n" + ret);
  info["expert_return"] = demos.MeanReturn();
  info["episodes"] = demos.episode_returns.size();
  info["transitions"] = demos.data.size();
  info["episode_returns"] = demos.episode_returns;
  info["episode_lengths"] = demos.episode_lengths;
  const std::string text = info.dump(1);
  base::WriteFileAtomically(
      DemosSidecarPath(csv_path), [&](std::ostream& out) { out << text << "\n"; }, "demos sidecar");
}

namespace {

constexpr const char* kKind = "irl-continuous";

struct ResolvedIrlRun {
  std::string experiment;
  std::string env_name;
  envs::EnvOptions env;
  IrlContinuousOptions options;
  toml::table toml;
};

ResolvedIrlRun Resolve(const toml::table& cfg) {
  ResolvedIrlRun run;
  const auto& schema = IrlContinuousOptions::Schema();
  std::vector<std::pair<std::string, const toml::node*>> leaves;
  config::Flatten(cfg, "", leaves);
  for (const auto& [path, node] : leaves) {
    if (config::ReadExperimentLeaf(path, *node, kKind, run.experiment)) continue;
    if (env_config::ReadEnvLeaf(path, *node, run.env_name, run.env)) continue;
    config::SetConfigField(schema, run.options, path, *node);
  }
  config::CheckExperimentName(run.experiment);
  env_config::CheckEnv(run.env_name, run.env);
  std::string why;
  if (!schema.Validate(run.options, &why) || !run.options.ppo.IsValid(&why) ||
      !run.options.irl.IsValid(&why))
    throw Error("config: " + config::QuoteConfigKey(schema.Keys(), why));
  run.toml.insert("experiment", toml::table{{"kind", kKind}, {"name", run.experiment}});
  run.toml.insert("env", env_config::ResolvedEnvTable(run.env_name, run.env));
  for (const auto& [key, text] : schema.Values(run.options))
    config::InsertTyped(run.toml, key, text);
  return run;
}

std::string G17(double v) {
  if (std::isnan(v)) return "nan";
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

irl::Demonstrations LoadDemos(const std::string& path, int episodes) {
  if (path.empty() || !fs::exists(path))
    throw Error("config key 'demos.path' = '" + path +
                "': no such file (write one with `rkhs irl demos`)");
  irl::Demonstrations d;
  d.data = base::ReadTransitionsCsv(path);
  const std::string side = DemosSidecarPath(path);
  std::ifstream in(side);
  if (!in) throw Error("demos.path = '" + path + "': its sidecar " + side + " is missing");
  nlohmann::json j;
  try {
    in >> j;
    d.episode_returns = j.at("episode_returns").get<std::vector<double>>();
    d.episode_lengths = j.at("episode_lengths").get<std::vector<int>>();
  } catch (const std::exception& e) {
    throw Error(side + ": " + e.what());
  }
  std::int64_t n = 0;
  for (int l : d.episode_lengths) n += l;
  if (n != d.data.size())
    throw Error(side + ": episode lengths sum to " + std::to_string(n) + " but " + path + " has " +
                std::to_string(d.data.size()) + " transitions");
  return irl::FirstEpisodes(d, episodes);
}

nlohmann::json Execute(const toml::table& cfg, const fs::path& run_dir) {
  const ResolvedIrlRun run = Resolve(cfg);
  const IrlContinuousOptions& o = run.options;
  const irl::Demonstrations demos = LoadDemos(o.demos_path, o.demos_episodes);
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  if (demos.data.dim() != env->spec().obs_dim)
    throw Error("demos.path = '" + o.demos_path + "': states of dimension " +
                std::to_string(demos.data.dim()) + ", environment '" + run.env_name + "' has " +
                std::to_string(env->spec().obs_dim));
  // Reference lines: the expert's return and the uniform random policy's (20 episodes).
  const double expert_return = demos.MeanReturn();
  const policy::SoftmaxPolicy uniform(env->spec().num_actions, env->spec().obs_dim);
  const double random_return = policy::RkhsPpo::Evaluate(uniform, *env, 20, o.ppo.seed, false);

  policy::RkhsPpo trainer(o.ppo);
  irl::ContinuousIrl irl(o.irl, demos.data, o.reward_kernel, o.ppo.krr.gamma, o.ppo.seed);
  policy::CsvLogger ppo_log((run_dir / "ppo_metrics.csv").string());
  trainer.AddCallback(&ppo_log);
  irl.Attach(trainer);
  const policy::Summary s = trainer.Train(*env);
  if (!s.usable()) throw Error("training failed: " + s.message);

  std::ofstream out(run_dir / "metrics.csv");
  if (!out) throw Error("cannot write " + (run_dir / "metrics.csv").string());
  out << "iteration,ppo_iteration,env_steps,wall_seconds,true_return,eval_return,"
         "episodes_finished,disc_log_loss,disc_heldout_log_loss,disc_accuracy,disc_l2,"
         "disc_iterations,disc_converged,kl,reward_rkhs_norm,reward_centers,"
         "absorbing_log_ratio,absorbing_reward,mean_learned_reward,irl_seconds,expert_return,"
         "random_return\n";
  for (const irl::IrlIteration& r : irl.iterations()) {
    const irl::DiscriminatorReport& d = r.discriminator;
    out << r.irl_iteration << "," << r.ppo_iteration << "," << r.env_steps << ","
        << G17(r.wall_seconds) << "," << G17(r.true_return) << "," << G17(r.eval_return) << ","
        << r.episodes_finished << "," << G17(d.log_loss) << "," << G17(d.heldout) << ","
        << G17(d.accuracy) << "," << G17(d.l2) << "," << d.iterations << ","
        << (d.converged ? 1 : 0) << "," << G17(r.kl) << "," << G17(r.reward_rkhs_norm) << ","
        << r.reward_centers << "," << G17(r.absorbing_log_ratio) << "," << G17(r.absorbing_reward)
        << "," << G17(r.mean_learned_reward) << "," << G17(r.seconds) << "," << G17(expert_return)
        << "," << G17(random_return) << "\n";
  }
  if (!out) throw Error("cannot write " + (run_dir / "metrics.csv").string());

  auto json_or_null = [](double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
  };
  nlohmann::json j;
  j["final_mean_return"] = json_or_null(s.final_mean_return);
  double final_eval = std::nan("");
  for (auto it = s.iterations.rbegin(); it != s.iterations.rend(); ++it)
    if (std::isfinite(it->eval_return)) {
      final_eval = it->eval_return;
      break;
    }
  j["final_eval_return"] = json_or_null(final_eval);
  j["expert_return"] = expert_return;
  j["random_return"] = random_return;
  // Fraction of the expert's return: R / R_E for positive returns (CartPole); for negative
  // returns (Acrobot) R_E / R (1 when equal, smaller when worse). normalized_return =
  // (R - R_random) / (R_E - R_random) is comparable across environments.
  auto fraction = [&](double r) {
    if (!std::isfinite(r)) return nlohmann::json();
    return nlohmann::json(expert_return > 0 ? r / expert_return : expert_return / r);
  };
  j["fraction_of_expert"] = fraction(s.final_mean_return);
  j["eval_fraction_of_expert"] = fraction(final_eval);
  j["normalized_return"] =
      json_or_null((s.final_mean_return - random_return) / (expert_return - random_return));
  j["demo_episodes"] = demos.episode_returns.size();
  j["demo_transitions"] = demos.data.size();
  j["steps_to_threshold"] =
      s.steps_to_threshold ? nlohmann::json(*s.steps_to_threshold) : nlohmann::json();
  j["env_steps"] = s.env_steps;
  j["irl_iterations"] = irl.iterations().size();
  j["update"] = std::string(base::EnumName(o.irl.update));
  j["env"] = run.env_name;
  j["backend"] = run.env.backend;
  j["training_status"] = std::string(base::EnumName(s.status));
  if (!irl.iterations().empty()) {
    j["final_disc_log_loss"] = irl.iterations().back().discriminator.log_loss;
    j["final_reward_rkhs_norm"] = irl.iterations().back().reward_rkhs_norm;
  }
  return j;
}

std::string DefaultConfig() {
  std::vector<base::FieldInfo> fields = config::ExperimentAndEnvFields(kKind);
  for (const base::FieldInfo& f : IrlContinuousOptions::Schema().Fields()) fields.push_back(f);
  return config::CommentedDefaults(
      "# Every key of an irl-continuous config at its default, with its meaning. A [sweep] table\n"
      "# maps keys to lists, e.g. \"irl.update\" = [\"functional\", \"gail\", \"airl\", "
      "\"fairl\"].\n",
      fields);
}

}  // namespace

ExperimentKind IrlContinuousExperimentKind() {
  ExperimentDriver d;
  d.resolve = [](const toml::table& c) { return Resolve(c).toml; };
  d.execute = Execute;
  return {kKind,
          "continuous inverse RL: kernel discriminator, functional / GAIL / AIRL / FAIRL reward "
          "updates, RKHS-PPO policy steps (seeds 000, 001)",
          d, DefaultConfig};
}

}  // namespace rkhs::experiments
