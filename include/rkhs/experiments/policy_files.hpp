// rkhs/experiments/policy_files.hpp — the runs' policy files and their evaluation
// (docs/cli.md "Policy files" and "rkhs eval"): every ppo and ppo-clip run writes its final
// policy as policy.bin in its run folder (inside the folder the runner publishes atomically),
// with the run's environment, resolved config and git commit in the header; `rkhs eval` reads
// one back and runs rl::MonteCarloEvaluate on the environment the file records (or another).
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "rkhs/base/image.hpp"
#include "rkhs/envs/registry.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/policy_file.hpp"
#include "rkhs/rl/stochastic_policy.hpp"

namespace rkhs::experiments {

/// The file name of a run's policy in its run folder.
inline constexpr const char* kPolicyFileName = "policy.bin";

/// The header record of a policy trained in a run: environment `env_name` with `env` (its
/// backend, time limit and every parameter the backend reads, in canonical text form), the
/// resolved config as config.toml holds it, and GitCommit().
rl::PolicyProvenance RunProvenance(const std::string& env_name, const envs::EnvOptions& env,
                                   const std::string& resolved_config);

/// Writes `state` (a trainer's checkpoint bytes) as run_dir/checkpoint.bin, atomically: a
/// base::StateArchive with format "rkhs-checkpoint", format_version 1, the run's resolved config
/// (config.toml's text) and the state.
void WriteRunCheckpoint(const std::filesystem::path& run_dir, const std::string& config,
                        const std::string& state);
/// The trainer state of run_dir/checkpoint.bin, or nothing when there is none. Throws
/// rkhs::Error "checkpoint 'PATH': ..." for a file that is not a checkpoint or was written for
/// another config than `config`.
std::optional<std::string> ReadRunCheckpoint(const std::filesystem::path& run_dir,
                                             const std::string& config);

/// A policy file opened to be run: the policy (RKHS softmax or PPO-clip MLP, as the file's kind
/// says) and the environment it runs on.
struct OpenedPolicy {
  rl::PolicyFile file;
  std::unique_ptr<rl::StochasticPolicy> policy;
  std::string env_name;          ///< the recorded environment, or `env`
  envs::EnvOptions env_options;  ///< its backend, time limit and parameters
  std::unique_ptr<rl::Environment> env;
};

/// Opens the policy file `path` with the environment it records (name, backend, time limit,
/// parameters), or `env` (then `backend`, default analytic), or the recorded one on another
/// `backend` (the parameters that backend does not read dropped). Throws rkhs::Error naming
/// `--env` / `--backend` or the file for a bad file, a file without an environment and no env,
/// or an environment whose observation size or action count differs from the policy's.
OpenedPolicy OpenPolicyFile(const std::string& path, const std::string& env,
                            const std::string& backend);

/// What `rkhs eval` does.
struct PolicyEvaluation {
  std::string policy;   ///< the policy file
  int episodes = 10;    ///< >= 1
  bool greedy = false;  ///< argmax actions instead of sampled ones
  /// The environment: "" = the one the file records (name, backend, time limit, parameters).
  std::string env;
  /// The backend: "" = the recorded one (with env = ""), else "analytic".
  std::string backend;
  std::uint64_t seed = 0;  ///< rl::MonteCarloEvaluate's seed (its episodes and action draws)
  /// Episodes are cut here when the environment has no time limit (RKHS-PPO's default).
  int max_episode_steps = 100000;
  /// --video: the first evaluation episode (its seeds, its actions) as a picture written here,
  /// at the environment's render_fps, at most video_max_frames frames: ".gif" an animated GIF,
  /// ".mp4" that GIF converted to H.264 by ffmpeg ($RKHS_FFMPEG, else ffmpeg on PATH; refused
  /// before the evaluation when it does not run). "" = none.
  std::string video;
  int video_max_frames = 1000;
};

/// The frames of evaluation episode 0 of `evaluation` (rl::MonteCarloEvaluate's seeds and
/// action draws): the reset state, then the state after every step, at most max_frames.
/// Throws rkhs::Error for an environment without pictures (envs::CanRender).
std::vector<base::Image> EpisodeFrames(const OpenedPolicy& opened, const PolicyEvaluation& e);

/// Evaluates the policy file: {"mean_return", "std_return" (population, ddof 0),
/// "episodes", "env", "backend"}, in that order (and "video", "video_frames" with --video). Throws
/// rkhs::Error naming the flag or the file (OpenPolicyFile) or --episodes.
nlohmann::ordered_json EvaluatePolicyFile(const PolicyEvaluation& evaluation);

}  // namespace rkhs::experiments
