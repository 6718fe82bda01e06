// Registry helpers shared by the classic-control entries (cartpole.cpp, acrobot.cpp): EnvOptions
// to ClassicControl<Task, Dynamics>::Options, and the constants `rkhs env info` lists.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "rkhs/base/enum_names.hpp"
#include "rkhs/envs/classic_control.hpp"
#include "rkhs/envs/registry.hpp"

namespace rkhs::envs::internal {

/// The EnvOptions keys that apply to a classic-control environment on Dynamics.
template <typename Env>
std::vector<std::string> ClassicKeys() {
  using D = typename Env::DynamicsType::Options;
  std::vector<std::string> keys;
  for (const std::string& key : D::Schema().Keys()) keys.push_back(key);
  keys.push_back("float32_observations");
  return keys;
}

/// The environment's options from EnvOptions: sentinel values (substeps 0, velocity_iterations
/// 0, position_iterations -1, empty integrator) keep the environment's defaults.
template <typename Env>
typename Env::Options ClassicOptions(const EnvOptions& o) {
  using O = typename Env::Options;
  O c;
  c.params.float32_observations = o.float32_observations;
  if (o.substeps > 0) c.substeps = o.substeps;
  if constexpr (requires(O & x) { x.velocity_iterations; }) {
    if (o.velocity_iterations > 0) c.velocity_iterations = o.velocity_iterations;
    if (o.position_iterations >= 0) c.position_iterations = o.position_iterations;
  }
  if constexpr (requires(O & x) { x.integrator; }) {
    if (!o.integrator.empty()) {
      c.integrator = base::ParseEnum<decltype(c.integrator)>(o.integrator, "integrator");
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

/// A backend entry for ClassicControl type Env.
template <typename Env>
EnvBackend ClassicBackend(std::string description) {
  EnvBackend b;
  b.name = Env::DynamicsType::kBackend;
  b.description = std::move(description);
  b.keys = ClassicKeys<Env>();
  b.make = [](const EnvOptions& o) -> std::unique_ptr<rl::Environment> {
    return std::make_unique<Env>(ClassicOptions<Env>(o));
  };
  b.constants = [] { return ClassicConstants<Env>(); };
  return b;
}

}  // namespace rkhs::envs::internal
