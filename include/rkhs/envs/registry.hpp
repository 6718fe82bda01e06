// rkhs/envs/registry.hpp — the environments built by name (gym.make's role; OpenSpiel's game
// registry). Every environment owns its parameters, as OpenSpiel's games do: a parameters
// struct with its own `Schema()` (CartPoleParameters, AcrobotParameters, BanditParameters, next
// to each environment's code). The registry composes them: one EnvironmentEntry per
// environment (name, description, its parameter schema, backends with their factories, time
// limit, reward threshold). A built-in environment's entry is one line of the list in
// src/envs/registry.cpp; any other program registers one with RegisterEnvironment (one line,
// e.g. tests/envs/toy_environment_test.cpp).
//
// EnvOptions is the generic carrier: backend, time limit and a name -> text map of parameters,
// checked against the named environment's schema. MakeEnvironment, `rkhs env info` /
// `env trace`, the experiments' `[env]` table, Python's rkhs.make and the conformance suite all
// read this one table; EnvSpecJson (spec_json.hpp) writes what they report.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"
#include "rkhs/rl/environment.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {

/// Parameters given to one environment: key -> text form (base/options.hpp's: "9.8", "true",
/// "[0.1, 0.9]", "semi-implicit"). A key that is not given keeps its default. The keys are those
/// of the environment's parameter schema (`rkhs env info` lists them); they are the `[env]` keys
/// of a config besides name, backend and max_episode_steps.
using EnvParameters = std::map<std::string, std::string>;

/// How MakeEnvironment builds an environment: the keys every environment has, and its own
/// parameters, validated against the named environment's schema (unknown keys, malformed values,
/// rules and keys the chosen backend does not read are refused, naming the key).
struct EnvOptions {
  /// A backend of the environment: "analytic" (Gymnasium's equations) or "box2d" (Box2D 2.4
  /// physics); the bandit has only "analytic". Default analytic: Gymnasium-exact and fastest.
  std::string backend = "analytic";
  /// TimeLimit length: -1 uses the registered default (500 for cartpole and acrobot, none for
  /// the one-step bandit); 0 returns the raw environment (never truncates); n > 0 wraps in
  /// TimeLimit(n).
  int max_episode_steps = -1;
  /// The environment's own parameters (see EnvParameters).
  EnvParameters parameters;

  /// Sets `key` from its text form; chainable. A key of Schema() (backend, max_episode_steps)
  /// is parsed at once (rkhs::Error naming the key for a malformed value); any other key is a
  /// parameter of the environment, kept as text and checked when the environment is built.
  /// The one way the `[env]` table of a config, rkhs.make's keywords and the command line set
  /// an environment's options.
  EnvOptions& Set(const std::string& key, std::string text);
  EnvOptions& Set(const std::string& key, const char* text) { return Set(key, std::string(text)); }
  /// Sets parameter `key` to a typed value in its text form (an int, a double, a bool, a list).
  template <typename T>
  requires base::OptionValue<T> EnvOptions& Set(const std::string& key, const T& value) {
    return Set(key, base::internal::Fmt(value));
  }

  /// The keys every environment has: backend and max_episode_steps.
  static const base::OptionSchema<EnvOptions>& Schema();
  /// True if the options are valid for environment `name` (a registered name, one of its
  /// backends, the generic rules, its parameters valid for its schema and read by that backend,
  /// and values the environment accepts); otherwise false with the reason.
  bool IsValid(const std::string& name, std::string* why) const;
};

/// Reads `values` into parameters struct P through its schema: every given key set, then every
/// rule checked. Throws rkhs::Error naming the key ("gravity = -1: must be > 0", "unknown
/// option 'foo' (known: ...)").
template <typename P>
P ReadParameters(const EnvParameters& values) {
  const base::OptionSchema<P>& schema = P::Schema();
  P p{};
  for (const auto& [key, text] : values) schema.Set(p, key, text);
  std::string why;
  if (!schema.Validate(p, &why)) throw Error(why);
  return p;
}

/// The parameter schema of one environment with its type erased: the fields (key, kind,
/// default, description, accepted values) and the reading of EnvParameters through the typed
/// schema of its parameters struct P.
class EnvParameterSchema {
 public:
  EnvParameterSchema() = default;
  /// The schema of parameters struct P (P::Schema()).
  template <typename P>
  static EnvParameterSchema Of() {
    EnvParameterSchema s;
    s.fields_ = P::Schema().Fields();
    s.values_ = [](const EnvParameters& values) {
      return P::Schema().Values(ReadParameters<P>(values));
    };
    return s;
  }

  const std::vector<base::FieldInfo>& Fields() const { return fields_; }
  /// The field `key`, or nullptr.
  const base::FieldInfo* Find(const std::string& key) const;
  /// (key, text) of every field with `values` applied, in schema order, each in the canonical
  /// text form of its type; throws rkhs::Error naming the key for an unknown key, a malformed
  /// value or a broken rule.
  std::vector<std::pair<std::string, std::string>> Values(const EnvParameters& values) const;

 private:
  std::vector<base::FieldInfo> fields_;
  std::function<std::vector<std::pair<std::string, std::string>>(const EnvParameters&)> values_;
};

/// One named value describing a backend (`rkhs env info` "constants"): a physical constant or
/// a default setting the backend resolves (e.g. substeps 0 -> 1).
struct EnvConstant {
  std::string key;
  base::ValueKind kind = base::ValueKind::kReal;  ///< how `text` reads
  std::string text;                               ///< its base/options.hpp text form
  std::string description;                        ///< one line, with units
};

/// A backend of a registered environment.
struct EnvBackend {
  std::string name;         ///< "analytic", "box2d"
  std::string description;  ///< one line
  /// The keys of the environment's parameter schema this backend does NOT read (they must keep
  /// their defaults with it), e.g. the Box2D solver iterations on the analytic backend.
  std::vector<std::string> ignored_keys;
  /// Builds the raw environment (no TimeLimit) from parameters whose keys the registry checked
  /// (known, read by this backend); throws rkhs::Error naming the key for a value it refuses.
  std::function<std::unique_ptr<rl::Environment>(const EnvParameters&)> make;
  /// The backend's constants and resolved default settings, with descriptions (may be empty).
  std::function<std::vector<EnvConstant>()> constants;
};

/// A backend built from parameters struct P: `make(const P&)` returns the raw environment.
template <typename P, typename F>
EnvBackend BackendOf(std::string name, std::string description, F make,
                     std::vector<std::string> ignored_keys = {}) {
  EnvBackend b;
  b.name = std::move(name);
  b.description = std::move(description);
  b.ignored_keys = std::move(ignored_keys);
  b.make = [make](const EnvParameters& values) -> std::unique_ptr<rl::Environment> {
    return make(ReadParameters<P>(values));
  };
  b.constants = [] { return std::vector<EnvConstant>(); };
  return b;
}

/// What the registry knows of one environment (Gymnasium's registration, OpenSpiel's GameType).
struct EnvironmentEntry {
  std::string name;         ///< "cartpole", "acrobot", "bandit"
  std::string description;  ///< one line, with the source
  /// Gymnasium-style id "Name-vN" ("CartPole-v1", Gymnasium's own where it has one): Python's
  /// env.spec.id is "rkhs/" + id, and rkhs.make finds the environment by it too
  /// (ResolveEnvironmentName). Empty: NAME + "-v0".
  std::string id;
  /// The environment's own parameters (EnvParameterSchema::Of<CartPoleParameters>(), ...).
  EnvParameterSchema parameters;
  std::vector<EnvBackend> backends;
  /// TimeLimit applied when EnvOptions::max_episode_steps = -1; 0: none (the one-step bandit).
  int max_episode_steps = 0;
  /// Gymnasium's "solved" return, if any (also in every spec the factory makes).
  std::optional<double> reward_threshold;
  /// Parameter keys always written to a resolved config, because they identify the instance
  /// (the bandit's arms); other keys are written when they differ from their defaults.
  std::vector<std::string> recorded_keys;
};

/// Every registered environment: the built-in ones, then those of RegisterEnvironment in call
/// order. A deque: references to entries stay valid as registrations are added.
const std::deque<EnvironmentEntry>& Environments();
/// Adds `entry` to the registry (before it is used concurrently, e.g. from a static
/// initializer: `const bool kToy = envs::RegisterEnvironment(ToyEntry());`). Throws
/// rkhs::Error for an empty name, a name already registered, no backends, or a backend without
/// a factory. Returns true.
bool RegisterEnvironment(EnvironmentEntry entry);
/// The entry of `name`; throws rkhs::Error "env = NAME: unknown (known: ...)".
const EnvironmentEntry& FindEnvironment(const std::string& name);
/// The backend `backend` of `name`; throws rkhs::Error for an unknown name or backend.
const EnvBackend& FindBackend(const std::string& name, const std::string& backend);
/// The registry name of `name_or_id`: a registered name ("cartpole"), or an entry's id with or
/// without the namespace "rkhs/" ("CartPole-v1", "rkhs/CartPole-v1"). Throws rkhs::Error
/// "env = X: unknown (known: ...)" listing names and ids.
std::string ResolveEnvironmentName(const std::string& name_or_id);
/// The id of `name` (EnvironmentEntry::id, or NAME-v0 when it has none); throws for an unknown
/// name.
std::string EnvironmentId(const std::string& name);
/// Registered environment names: {"cartpole", "acrobot", "bandit", ...}.
std::vector<std::string> EnvironmentNames();
/// Backends of `name`: {"analytic", "box2d"} or {"analytic"}; throws for an unknown name.
std::vector<std::string> EnvironmentBackends(const std::string& name);
/// The parameters of `name` that `backend` reads, in schema order, with their defaults.
std::vector<base::FieldInfo> EnvironmentParameters(const std::string& name,
                                                   const std::string& backend);
/// (key, text) of every parameter `options.backend` of `name` reads, with `options` applied, in
/// canonical text form; throws rkhs::Error as MakeEnvironment does for invalid parameters.
std::vector<std::pair<std::string, std::string>> ParameterValues(const std::string& name,
                                                                 const EnvOptions& options);

/// The keys of EnvOptions::Set for environment `name`: the generic ones (Schema(): backend,
/// max_episode_steps), then its parameters (those of every backend), with kinds, defaults and
/// descriptions. For an empty `name`, those of every registered environment, a key shared by
/// several listed once (the first's). The `[env]` keys of a config besides name.
std::vector<base::FieldInfo> EnvOptionFields(const std::string& name = "");

/// Builds environment `name` with `options`, wrapped in TimeLimit as gym.make does (see
/// EnvOptions::max_episode_steps). Throws rkhs::Error naming the key and value for an unknown
/// name or backend or invalid options.
std::unique_ptr<rl::Environment> MakeEnvironment(const std::string& name,
                                                 const EnvOptions& options = {});

}  // namespace rkhs::envs
