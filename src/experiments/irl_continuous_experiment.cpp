// The irl-continuous experiment kind: TOML config <-> IrlContinuousOptions, one IRL run.
#include "rkhs/experiments/irl_continuous_experiment.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>

#include "rkhs/base/atomic_file.hpp"
#include "rkhs/base/columns.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/experiments/option_json.hpp"
#include "rkhs/experiments/policy_files.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/policy/training_callbacks.hpp"
#include "rkhs/rl/evaluation.hpp"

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
               "use the first N episodes of the file (0: all)", base::InRange(0, 1'000'000))
          .Add("demos.expert_policy", &O::demos_expert_policy,
               "the demonstrator's policy file: expert_return = its evaluation on the run's "
               "evaluation episodes (empty: the demonstrations' mean return)");
  return schema;
}

bool IrlContinuousOptions::IsValid(std::string* why) const {
  return Schema().Validate(*this, why) && ppo.IsValid(why) && irl.IsValid(why);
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

base::ColumnTable<irl::IrlIteration> IrlContinuousMetricsTable(double expert_return,
                                                               double random_return) {
  using R = irl::IrlIteration;
  using base::Integer;
  using base::Real;
  return base::ColumnTable<R>({
      Integer<R>("iteration", [](const R& r) { return r.irl_iteration; }),
      Integer<R>("ppo_iteration", [](const R& r) { return r.ppo_iteration; }),
      Integer<R>("env_steps", [](const R& r) { return static_cast<double>(r.env_steps); }),
      base::Seconds<R>("wall_seconds", [](const R& r) { return r.wall_seconds; }),
      Real<R>("true_return", [](const R& r) { return r.true_return; }),
      Real<R>("eval_return", [](const R& r) { return r.eval_return; }),
      Integer<R>("episodes_finished", [](const R& r) { return r.episodes_finished; }),
      Real<R>("disc_log_loss", [](const R& r) { return r.discriminator.log_loss; }),
      Real<R>("disc_heldout_log_loss", [](const R& r) { return r.discriminator.heldout; }),
      Real<R>("disc_accuracy", [](const R& r) { return r.discriminator.accuracy; }),
      Real<R>("disc_l2", [](const R& r) { return r.discriminator.l2; }),
      Integer<R>("disc_iterations", [](const R& r) { return r.discriminator.iterations; }),
      Integer<R>("disc_converged", [](const R& r) { return r.discriminator.converged ? 1 : 0; }),
      Real<R>("kl", [](const R& r) { return r.kl; }),
      Real<R>("reward_rkhs_norm", [](const R& r) { return r.reward_rkhs_norm; }),
      Integer<R>("reward_centers",
                 [](const R& r) { return static_cast<double>(r.reward_centers); }),
      Real<R>("absorbing_log_ratio", [](const R& r) { return r.absorbing_log_ratio; }),
      Real<R>("absorbing_reward", [](const R& r) { return r.absorbing_reward; }),
      Real<R>("mean_learned_reward", [](const R& r) { return r.mean_learned_reward; }),
      Real<R>("vairl_beta", [](const R& r) { return r.discriminator.bottleneck_beta; }),
      Real<R>("vairl_kl", [](const R& r) { return r.discriminator.bottleneck_kl; }),
      Real<R>("vairl_sigma", [](const R& r) { return r.discriminator.encoder_sigma; }),
      Real<R>("irl_step", [](const R& r) { return r.step; }),
      Integer<R>("reward_updated", [](const R& r) { return r.reward_updated; }),
      base::Seconds<R>("irl_seconds", [](const R& r) { return r.seconds; }),
      Real<R>("expert_return", [expert_return](const R&) { return expert_return; }),
      Real<R>("random_return", [random_return](const R&) { return random_return; }),
  });
}

namespace irl_continuous_kind {

constexpr const char* kKind = "irl-continuous";

using Options = IrlContinuousOptions;

// The demonstrations file and its sidecar exist and are files (checked before any run starts,
// and again when the run reads them).
void CheckDemos(const std::string& path) {
  if (path.empty() || !fs::exists(path))
    throw Error("config key 'demos.path' = '" + path +
                "': no such file (write one with `rkhs irl demos`)");
  base::CheckInputFile(path, "config key 'demos.path'", base::kMaxCsvFileBytes);
  const std::string side = DemosSidecarPath(path);
  if (!fs::exists(side))
    throw Error("config key 'demos.path' = '" + path + "': its sidecar " + side + " is missing");
}

// The demonstrator's policy file of demos.expert_policy, opened to be evaluated on `env` (its
// observation size and action count checked); errors name the key.
OpenedPolicy OpenExpertPolicy(const std::string& path, const std::string& env_name,
                              const envs::EnvOptions& env) {
  const std::string key = "config key 'demos.expert_policy' = '" + path + "'";
  if (!fs::exists(path)) throw Error(key + ": no such file");
  try {
    return OpenPolicyFile(path, env_name, env.backend);
  } catch (const Error& e) {
    throw Error(key + ": " + e.what());
  }
}

irl::Demonstrations LoadDemos(const std::string& path, int episodes) {
  CheckDemos(path);
  irl::Demonstrations d;
  d.data = base::ReadTransitionsCsv(path);
  const std::string side = DemosSidecarPath(path);
  const std::string text = base::ReadInputFile(side, "demos sidecar");
  base::CheckJsonDepth(text, side);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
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

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  const IrlContinuousOptions& o = run.options;
  const irl::Demonstrations demos = LoadDemos(o.demos_path, o.demos_episodes);
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  if (demos.data.dim() != env->spec().obs_dim)
    throw Error("demos.path = '" + o.demos_path + "': states of dimension " +
                std::to_string(demos.data.dim()) + ", environment '" + run.env_name + "' has " +
                std::to_string(env->spec().obs_dim));
  // Reference lines: the expert's return and the uniform random policy's (20 episodes). With
  // demos.expert_policy the expert is its policy file evaluated exactly as the learner's
  // evaluations are (RkhsPpo's: eval.episodes episodes, the run's seed, sampled actions).
  const double demos_return = demos.MeanReturn();
  double expert_return = demos_return;
  if (!o.demos_expert_policy.empty()) {
    const OpenedPolicy expert = OpenExpertPolicy(o.demos_expert_policy, run.env_name, run.env);
    rl::EvaluationOptions eo;
    eo.episodes = o.ppo.eval_episodes;
    eo.seed = o.ppo.seed;
    eo.max_episode_steps = o.ppo.eval_max_episode_steps;
    expert_return = rl::MonteCarloEvaluate(*expert.policy, *env, eo).mean_return;
  }
  const policy::SoftmaxPolicy uniform(env->spec().num_actions, env->spec().obs_dim);
  const double random_return = policy::RkhsPpo::Evaluate(uniform, *env, 20, o.ppo.seed, false);

  policy::RkhsPpo trainer(o.ppo);
  irl::ContinuousIrl irl(o.irl, demos.data, o.reward_kernel, o.ppo.krr.gamma, o.ppo.seed);
  policy::CsvLogger ppo_log((run_dir / "ppo_metrics.csv").string());
  trainer.AddCallback(&ppo_log);
  irl.Attach(trainer);
  const policy::Summary s = trainer.Train(*env);
  if (!s.usable()) throw Error("training failed: " + s.message);

  ppo_log.Close();
  base::WriteRecordsCsv((run_dir / "metrics.csv").string(),
                        IrlContinuousMetricsTable(expert_return, random_return), irl.iterations());

  nlohmann::json j;
  j["final_mean_return"] = NumberOrNull(s.final_mean_return);
  double final_eval = std::nan("");
  for (auto it = s.iterations.rbegin(); it != s.iterations.rend(); ++it)
    if (std::isfinite(it->eval_return)) {
      final_eval = it->eval_return;
      break;
    }
  j["final_eval_return"] = NumberOrNull(final_eval);
  j["expert_return"] = expert_return;
  j["demos_return"] = demos_return;
  j["expert_policy"] = o.demos_expert_policy;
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
      NumberOrNull((s.final_mean_return - random_return) / (expert_return - random_return));
  j["demo_episodes"] = demos.episode_returns.size();
  j["demo_transitions"] = demos.data.size();
  j["steps_to_threshold"] =
      s.steps_to_threshold ? nlohmann::json(*s.steps_to_threshold) : nlohmann::json();
  j["env_steps"] = s.env_steps;
  j["irl_iterations"] = irl.iterations().size();
  j["update"] = std::string(base::EnumName(o.irl.update));
  j["env"] = run.env_name;
  j["backend"] = run.env.backend;
  j["env_spec"] = EnvSpecBlock(run.env_name, run.env, env->spec());
  j["training_status"] = std::string(base::EnumName(s.status));
  if (!irl.iterations().empty()) {
    j["final_disc_log_loss"] = irl.iterations().back().discriminator.log_loss;
    j["final_reward_rkhs_norm"] = irl.iterations().back().reward_rkhs_norm;
  }
  return j;
}

}  // namespace irl_continuous_kind

ExperimentKind IrlContinuousExperimentKind() {
  return MakeKind(KindSpec<irl_continuous_kind::Options>{
      irl_continuous_kind::kKind,
      "continuous inverse RL: kernel discriminator, functional / GAIL / AIRL / FAIRL reward "
      "updates, RKHS-PPO policy steps (seeds 000, 001)",
      EnvUse::kRequired,
      "Every key of an irl-continuous config at its default, with its meaning. A [sweep] table\n"
      "maps keys to lists, e.g. \"irl.update\" = [\"functional\", \"gail\", \"airl\", \"fairl\"].",
      irl_continuous_kind::Execute,
      [](Run<irl_continuous_kind::Options>& run) {
        // The IRL's policy starts from the uniform one (a warm start is not part of its loop).
        if (!run.options.ppo.initial_policy.empty())
          throw Error("config key 'policy.initial' = '" + run.options.ppo.initial_policy +
                      "': not read by kind irl-continuous (its policy starts uniform)");
      },
      [](const Run<irl_continuous_kind::Options>& run) {
        irl_continuous_kind::CheckDemos(run.options.demos_path);
        if (!run.options.demos_expert_policy.empty())
          irl_continuous_kind::OpenExpertPolicy(run.options.demos_expert_policy, run.env_name,
                                                run.env);
      }});
}

}  // namespace rkhs::experiments
