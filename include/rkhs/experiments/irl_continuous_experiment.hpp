// rkhs/experiments/irl_continuous_experiment.hpp — the irl-continuous experiment kind: inverse RL
// on CartPole / Acrobot from `rkhs irl demos` demonstrations, RKHS-PPO as the policy step and a
// kernel discriminator's reward update (rkhs::irl::ContinuousIrl).
#pragma once

#include <string>

#include "rkhs/base/columns.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/irl/continuous_irl.hpp"
#include "rkhs/irl/demonstrations.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"

namespace rkhs::experiments {

struct IrlContinuousOptions {
  policy::RkhsPpo::Options ppo;         ///< every RKHS-PPO key (training.*, schedule.*, krr.*, ...)
  irl::ContinuousIrlOptions irl;        ///< irl.*, discriminator.*
  kernels::KernelParams reward_kernel;  ///< reward_kernel.*: the discriminator's state kernel
  /// demos.path: a transitions CSV of `rkhs irl demos` (README's CartPole file by default).
  std::string demos_path = "results/demos/cartpole_box2d_50.csv";
  int demos_episodes = 10;  ///< demos.episodes: the first N episodes of the file (0: all)
  /// demos.expert_policy: the saved policy (a run's policy.bin) that recorded the demonstrations.
  /// When set, summary.json's expert_return is this policy evaluated as the learner's
  /// evaluations are (eval.episodes episodes of the run's environment with the run's seed: the
  /// same episode seeds, sampled actions) and demos_return the demonstrations' mean; when
  /// empty (the default), expert_return is the demonstrations' mean return.
  std::string demos_expert_policy;
  static const base::OptionSchema<IrlContinuousOptions>& Schema();
  /// The schema's rules, then RKHS-PPO's and the IRL options' own.
  bool IsValid(std::string* why) const;
};

/// Kind "irl-continuous".
ExperimentKind IrlContinuousExperimentKind();

/// metrics.csv's columns of an irl-continuous run: one row per IRL iteration (iteration,
/// ppo_iteration, env_steps, the returns, the discriminator's report, kl, the reward's size, the
/// absorbing state's figures, irl_seconds), then the run's two reference returns as constant
/// columns (NaN where unknown). The kind and the Python bindings read this one table.
base::ColumnTable<irl::IrlIteration> IrlContinuousMetricsTable(double expert_return,
                                                               double random_return);

/// The sidecar of a demonstrations CSV (`rkhs irl demos` writes PATH.json beside PATH).
std::string DemosSidecarPath(const std::string& csv_path);

/// Writes demonstrations as `rkhs irl demos` does: the transitions CSV at csv_path headed by
/// `# <first line of description>` and `# expert_return = R`, and the sidecar PATH.json with
/// `info`'s fields plus expert_return, episodes, transitions, episode_returns, episode_lengths.
void WriteDemos(const std::string& csv_path, const irl::Demonstrations& demos,
                const std::string& description, nlohmann::json info);

}  // namespace rkhs::experiments
