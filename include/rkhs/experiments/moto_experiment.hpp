// rkhs/experiments/moto_experiment.hpp — the experiment kind "moto": one run of MOTO
// (rkhs::search::RunMoto, time-indexed linear-Gaussian policies) or of one of its episodic
// baselines, REPS or MORE on a linear feedback policy u = W obs + w0 (search::LinearFeedbackReturn,
// one episode per parameter sample), on Pendulum (the continuous-action table,
// envs/continuous_registry.hpp). The config has [experiment] (kind, name, seed), [method] name,
// [env] max_episode_steps, [pendulum] (every PendulumParameters key; the kind's default initial
// state is "bottom", the swing-up task), [moto] (MotoOptions but seed and eval_episodes),
// [search] (EpisodicSearchOptions but algorithm and seed), [eval] episodes and [reference]
// switch_angle. Every run also evaluates the reference energy-pumping + LQR controller
// (envs::PendulumSwingUpController) on the same evaluation episodes (summary reference_return).
// metrics.csv: the trainers' ten columns, episodes, then the method's own (docs/interfaces.md).
#pragma once

#include <cstdint>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/envs/pendulum.hpp"
#include "rkhs/experiments/experiment_kind.hpp"
#include "rkhs/search/episodic_search.hpp"
#include "rkhs/search/moto.hpp"

namespace rkhs::experiments {

enum class MotoMethod { kMoto, kReps, kMore };
constexpr auto EnumNamesOf(MotoMethod) {
  return base::EnumTable<MotoMethod, 3>{
      "method",
      {{{MotoMethod::kMoto, "moto"}, {MotoMethod::kReps, "reps"}, {MotoMethod::kMore, "more"}}}};
}

struct MotoRunOptions {
  std::uint64_t seed = 0;
  MotoMethod method = MotoMethod::kMoto;
  int max_episode_steps = 200;
  envs::PendulumParameters pendulum = [] {
    envs::PendulumParameters p;
    p.initial = envs::PendulumInitial::kBottom;
    return p;
  }();
  search::MotoOptions moto;
  search::EpisodicSearchOptions search = [] {
    search::EpisodicSearchOptions s;
    s.samples_per_iteration = 20;
    s.max_iterations = 100;
    s.target_distance = 0.0;
    return s;
  }();
  int eval_episodes = 20;
  double switch_angle = 0.6;

  static const base::OptionSchema<MotoRunOptions>& Schema();
  bool IsValid(std::string* why) const { return Schema().Validate(*this, why); }
};

ExperimentKind MotoExperimentKind();

}  // namespace rkhs::experiments
