// `rkhs eval`: the mean return of a saved policy (docs/cli.md "rkhs eval").
#include <iostream>
#include <memory>

#include "command.hpp"
#include "rkhs/experiments/policy_files.hpp"

namespace rkhs::cli {
namespace {

void InstallEvalCommand(CLI::App& app) {
  auto e = std::make_shared<experiments::PolicyEvaluation>();
  CLI::App* cmd = app.add_subcommand(
      "eval", "Mean return of a policy file (policy.bin of a run) over seeded episodes");
  cmd->add_option("--policy", e->policy, "the policy file")->required();
  cmd->add_option("--episodes", e->episodes, "episodes (>= 1)")->capture_default_str();
  cmd->add_flag("--greedy", e->greedy, "argmax actions (default: sampled from the policy)");
  cmd->add_option("--env", e->env,
                  "environment (default: the one the file records, with its parameters)");
  cmd->add_option("--backend", e->backend,
                  "backend (default: the recorded one; with --env: analytic)");
  cmd->add_option("--seed", e->seed,
                  "seed of the episodes and action draws (a run's eval uses its experiment.seed)")
      ->capture_default_str();
  cmd->add_option(
      "--video", e->video,
      "write the first evaluation episode as a picture (cartpole, acrobot): FILE.gif an "
      "animated GIF, FILE.mp4 an H.264 video through ffmpeg ($RKHS_FFMPEG or ffmpeg "
      "on PATH)");
  cmd->add_option("--video-frames", e->video_max_frames, "most frames of --video")
      ->capture_default_str();
  cmd->callback([e] { std::cout << experiments::EvaluatePolicyFile(*e).dump() << "\n"; });
}

}  // namespace

RKHS_REGISTER_COMMAND(InstallEvalCommand);

}  // namespace rkhs::cli
