// The ppo-clip experiment kind: TOML config <-> PpoClipRunOptions and EnvOptions, one run
// (on_policy_kind.hpp, shared with the trpo kind).
#include "rkhs/experiments/ppo_clip_experiment.hpp"

#include "on_policy_kind.hpp"
#include "rkhs/base/input_file.hpp"
#include "rkhs/rl/policy_file.hpp"

namespace rkhs::experiments {
namespace fs = std::filesystem;

namespace ppo_clip_kind {
constexpr const char* kSection = "ppo_clip";
}  // namespace ppo_clip_kind

const base::OptionSchema<PpoClipRunOptions>& PpoClipRunOptions::Schema() {
  static const auto schema = on_policy_kind::Schema<PpoClipRunOptions>(ppo_clip_kind::kSection);
  return schema;
}

bool PpoClipRunOptions::IsValid(std::string* why) const {
  return on_policy_kind::IsValid(*this, ppo_clip_kind::kSection, why);
}

namespace ppo_clip_kind {

using Options = PpoClipRunOptions;

nlohmann::json Execute(const Run<Options>& run, const fs::path& run_dir) {
  return on_policy_kind::Execute<search::PpoClip, search::PpoClipIteration>(
      run, run_dir, search::PpoClipMetricsTable(), kSection);
}

// ppo_clip.initial: the resolved config records the file's content hash (ppo_clip.initial_hash)
// when the file can be read and the config gives none, as the ppo kind does for policy.initial,
// so that config.toml and policy.bin's provenance name the very file the run started from. A
// missing file is the preflight's error.
void Finish(Run<Options>& run) {
  search::PpoClip::Options& o = run.options.trainer;
  o.seed = run.options.seed;
  if (o.initial_policy.empty() || !o.initial_policy_hash.empty()) return;
  std::error_code ec;
  if (!fs::is_regular_file(o.initial_policy, ec)) return;
  o.initial_policy_hash = rl::Fnv1a64Hex(base::ReadInputFile(
      o.initial_policy, "config key 'ppo_clip.initial'", rl::kMaxPolicyFileBytes));
  if (toml::table* section = run.toml[kSection].as_table())
    section->insert_or_assign("initial_hash", o.initial_policy_hash);
}

// The initial policy file, checked before any run starts: a PPO-clip network with the recorded
// hash, of the environment's sizes and the options' hidden layers (PpoClip::Train's checks).
void Preflight(const Run<Options>& run) {
  const search::PpoClip::Options& o = run.options.trainer;
  if (o.initial_policy.empty()) return;
  const std::string key = "config key 'ppo_clip.initial' = '" + o.initial_policy + "'";
  search::MlpPolicy pi = [&] {
    try {
      return search::PpoClip::LoadInitialPolicy(o.initial_policy, o.initial_policy_hash);
    } catch (const Error& e) {
      // The trainer's "initial = 'PATH': ..." as the config key.
      const std::string plain = "initial = '" + o.initial_policy + "'";
      const std::string message = e.what();
      throw Error(message.rfind(plain, 0) == 0 ? key + message.substr(plain.size()) : message);
    }
  }();
  const auto env = envs::MakeEnvironment(run.env_name, run.env);
  search::PpoClip::CheckInitialPolicy(o, env->spec(), pi, key);
}

const KindSpec<Options>& Spec() {
  static const KindSpec<Options> spec{
      "ppo-clip",
      "PPO-clip with GAE, CleanRL's defaults: the deep-RL baseline (rkhs::search, seed 003)",
      EnvUse::kRequired,
      "Every key of a ppo-clip config at its default, with its meaning (CleanRL's ppo.py\n"
      "defaults). A [sweep] table maps keys to lists, e.g. seed = [0, 1, 2].",
      Execute,
      Finish,
      Preflight};
  return spec;
}

}  // namespace ppo_clip_kind

ExperimentKind PpoClipExperimentKind() { return MakeKind(ppo_clip_kind::Spec()); }

}  // namespace rkhs::experiments
