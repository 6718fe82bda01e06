// rkhs/experiments/irl_continuous_experiment.hpp — the irl-continuous experiment kind: inverse RL
// on CartPole / Acrobot from `rkhs irl demos` demonstrations, RKHS-PPO as the policy step and a
// kernel discriminator's reward update (rkhs::irl::ContinuousIrl).
#pragma once

#include <string>

#include "rkhs/base/options.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/experiments/runner.hpp"
#include "rkhs/irl/continuous_irl.hpp"
#include "rkhs/kernels/kernels.hpp"
#include "rkhs/policy/rkhs_ppo.hpp"

namespace rkhs::experiments {

struct IrlContinuousOptions {
  policy::RkhsPpo::Options ppo;      ///< every RKHS-PPO key (training.*, schedule.*, krr.*, ...)
  irl::ContinuousIrlOptions irl;     ///< irl.*, discriminator.*
  kernels::KernelParams reward_kernel;  ///< reward_kernel.*: the discriminator's state kernel
  std::string demos_path;            ///< demos.path: a transitions CSV of `rkhs irl demos`
  int demos_episodes = 10;           ///< demos.episodes: the first N episodes of the file (0: all)
  static const base::OptionSchema<IrlContinuousOptions>& Schema();
};

/// Kind "irl-continuous".
ExperimentKind IrlContinuousExperimentKind();

/// The sidecar of a demonstrations CSV (`rkhs irl demos` writes PATH.json beside PATH).
std::string DemosSidecarPath(const std::string& csv_path);

}  // namespace rkhs::experiments
