// Registry helpers shared by the classic-control entries (cartpole.cpp, acrobot.cpp): the
// integration settings every classic-control parameters struct adds to its task's Params, their
// translation to ClassicControl<Task, Dynamics>::Options, and the constants `rkhs env info`
// lists.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/classic_control.hpp"
#include "rkhs/envs/limits.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs::internal {

/// The schema of a classic-control parameters struct P (derived from Params, with substeps,
/// integrator, velocity_iterations and position_iterations): Params' fields under their own
/// keys, then the integration settings with 0 / empty / -1 meaning the backend's default.
template <typename P, typename Params>
base::OptionSchema<P> ClassicParametersSchema(const base::OptionSchema<Params>& params,
                                              const std::string& integrator_description) {
  return base::OptionSchema<P>()
      .Nest(
          "", [](P& p) -> Params& { return p; }, params)
      .Add("substeps", &P::substeps,
           "integration sub-steps per decision step; 0 the backend's default",
           base::InRange(0, limits::kSubsteps))
      .Add("integrator", &P::integrator, integrator_description)
      .Add("velocity_iterations", &P::velocity_iterations,
           "box2d velocity solver iterations per b2World::Step; 0 the default",
           base::InRange(0, limits::kSolverIterations))
      .Add("position_iterations", &P::position_iterations,
           "box2d position solver iterations per b2World::Step; -1 the default",
           base::InRange(-1, limits::kSolverIterations));
}

/// The keys of a classic-control parameters struct that the backend of Env does not read: the
/// Box2D solver iterations on an analytic backend, the integrator on Box2D.
template <typename Env>
std::vector<std::string> ClassicIgnoredKeys() {
  using O = typename Env::Options;
  std::vector<std::string> keys;
  if constexpr (!requires(O & x) { x.velocity_iterations; }) {
    keys.push_back("velocity_iterations");
    keys.push_back("position_iterations");
  }
  if constexpr (!requires(O & x) { x.integrator; }) keys.push_back("integrator");
  return keys;
}

/// The environment's options from its parameters: the task's Params as given; sentinel values
/// (substeps 0, velocity_iterations 0, position_iterations -1, empty integrator) keep the
/// dynamics' defaults.
template <typename Env, typename P>
typename Env::Options ClassicOptions(const P& p) {
  using O = typename Env::Options;
  O c;
  c.params = static_cast<const typename Env::Params&>(p);
  if (p.substeps > 0) c.substeps = p.substeps;
  if constexpr (requires(O & x) { x.velocity_iterations; }) {
    if (p.velocity_iterations > 0) c.velocity_iterations = p.velocity_iterations;
    if (p.position_iterations >= 0) c.position_iterations = p.position_iterations;
  }
  if constexpr (requires(O & x) { x.integrator; }) {
    if (!p.integrator.empty()) {
      c.integrator = base::ParseEnum<decltype(c.integrator)>(p.integrator, "integrator");
    }
  }
  return c;
}

template <typename O>
void AppendConstants(const base::OptionSchema<O>& schema, const O& values,
                     std::vector<EnvConstant>& out) {
  const std::vector<base::FieldInfo> fields = schema.Fields();
  const auto texts = schema.Values(values);
  for (std::size_t i = 0; i < fields.size(); ++i) {
    out.push_back({fields[i].key, fields[i].kind, texts[i].second, fields[i].description});
  }
}

/// The task's parameters and the dynamics' settings at their defaults.
template <typename Env>
std::vector<EnvConstant> ClassicConstants() {
  using D = typename Env::DynamicsType::Options;
  const typename Env::Options defaults;
  std::vector<EnvConstant> out;
  AppendConstants(Env::Params::Schema(), defaults.params, out);
  AppendConstants(D::Schema(), static_cast<const D&>(defaults), out);
  return out;
}

/// A backend entry for ClassicControl type Env built from parameters struct P. Dynamics with one
/// integrator (no `integrator` option) may name it in `sole_integrator` (key "integrator", kind
/// text, its name and description): the backend then reads the key, accepting only that name
/// or empty, and lists it among its constants.
template <typename Env, typename P>
EnvBackend ClassicBackend(std::string description,
                          std::optional<EnvConstant> sole_integrator = std::nullopt) {
  std::vector<std::string> ignored = ClassicIgnoredKeys<Env>();
  if (sole_integrator) std::erase(ignored, sole_integrator->key);
  EnvBackend b = BackendOf<P>(
      Env::DynamicsType::kBackend, std::move(description),
      [sole_integrator](const P& p) {
        if (sole_integrator && !p.integrator.empty() && p.integrator != sole_integrator->text) {
          throw Error("integrator = " + p.integrator + ": " + Env::TaskType::kName + " uses " +
                      sole_integrator->text);
        }
        return std::make_unique<Env>(ClassicOptions<Env>(p));
      },
      std::move(ignored));
  b.constants = [sole_integrator] {
    std::vector<EnvConstant> out = ClassicConstants<Env>();
    if (sole_integrator) out.push_back(*sole_integrator);
    return out;
  };
  return b;
}

/// The registry entry of classic-control task Task with parameters struct P: its name, the
/// `description`, P's schema, the `backends` and Gymnasium's TimeLimit and "solved" return.
template <typename Task, typename P>
EnvironmentEntry ClassicEntry(std::string description, std::vector<EnvBackend> backends) {
  EnvironmentEntry e;
  e.name = Task::kName;
  e.id = Task::kGymnasiumId;
  e.description = std::move(description);
  e.parameters = EnvParameterSchema::Of<P>();
  e.backends = std::move(backends);
  e.max_episode_steps = Task::kMaxEpisodeSteps;
  e.reward_threshold = Task::kRewardThreshold;
  return e;
}

}  // namespace rkhs::envs::internal
