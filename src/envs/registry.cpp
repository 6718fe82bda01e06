// The environment registry: the table of entries, the generic EnvOptions schema, the checks of
// an environment's parameters against its entry and the factory. Nothing here names a concrete
// environment except the one list of built-in entries in Environments().
#include "rkhs/envs/registry.hpp"

#include <algorithm>

#include "internal.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/envs/acrobot.hpp"
#include "rkhs/envs/bandit.hpp"
#include "rkhs/envs/cartpole.hpp"
#include "rkhs/envs/limits.hpp"
#include "rkhs/rl/time_limit.hpp"

namespace rkhs::envs {

namespace {

// "a, b, c".
std::string JoinComma(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& item : items) out += (out.empty() ? "" : ", ") + item;
  return out;
}

bool Reads(const EnvBackend& backend, const std::string& key) {
  return std::find(backend.ignored_keys.begin(), backend.ignored_keys.end(), key) ==
         backend.ignored_keys.end();
}

// The parameter keys `backend` of `entry` reads, in schema order.
std::vector<std::string> ReadKeys(const EnvironmentEntry& entry, const EnvBackend& backend) {
  std::vector<std::string> keys;
  for (const auto& f : entry.parameters.Fields())
    if (Reads(backend, f.key)) keys.push_back(f.key);
  return keys;
}

std::deque<EnvironmentEntry>& Table() {
  // The built-in environments: a new one adds its entry here (and its sources to
  // src/CMakeLists.txt). Other programs call RegisterEnvironment.
  static std::deque<EnvironmentEntry> entries = {CartPoleEntry(), AcrobotEntry(), BanditEntry()};
  return entries;
}

// The checks that need no environment: name, backend, the generic rules, and every given
// parameter known, well formed, within its rules and read by the backend. Returns "" or the
// first problem, naming the key.
std::string CheckWithoutBuilding(const std::string& name, const EnvOptions& options) {
  const EnvironmentEntry* entry = nullptr;
  for (const auto& e : Environments()) {
    if (e.name == name) entry = &e;
  }
  if (entry == nullptr)
    return "env = " + name + ": unknown (known: " + JoinComma(EnvironmentNames()) + ")";
  const EnvBackend* backend = nullptr;
  for (const auto& b : entry->backends) {
    if (b.name == options.backend) backend = &b;
  }
  if (backend == nullptr) {
    return "backend = " + options.backend + ": not a backend of " + name + " (" +
           JoinComma(EnvironmentBackends(name)) + ")";
  }
  std::string why;
  if (!EnvOptions::Schema().Validate(options, &why)) return why;
  for (const auto& [key, text] : options.parameters) {
    if (entry->parameters.Find(key) == nullptr || !Reads(*backend, key)) {
      std::vector<std::string> keys = {"backend", "max_episode_steps"};
      for (const auto& k : ReadKeys(*entry, *backend)) keys.push_back(k);
      return key + " = " + text + ": not a parameter of " + name + " with backend " +
             backend->name + " (its parameters: " + JoinComma(keys) + ")";
    }
  }
  try {
    (void)entry->parameters.Values(options.parameters);
  } catch (const Error& e) {
    return e.what();
  }
  return {};
}

}  // namespace

// ---- parameter schemas
// ---------------------------------------------------------------------------

const base::FieldInfo* EnvParameterSchema::Find(const std::string& key) const {
  for (const auto& f : fields_)
    if (f.key == key) return &f;
  return nullptr;
}

std::vector<std::pair<std::string, std::string>> EnvParameterSchema::Values(
    const EnvParameters& values) const {
  if (!values_) {
    // An entry without parameters.
    if (!values.empty()) throw Error("unknown option '" + values.begin()->first + "' (known: )");
    return {};
  }
  return values_(values);
}

// ---- the table
// -----------------------------------------------------------------------------------

const std::deque<EnvironmentEntry>& Environments() { return Table(); }

bool RegisterEnvironment(EnvironmentEntry entry) {
  if (entry.name.empty()) throw Error("RegisterEnvironment: the entry has no name");
  for (const auto& e : Table()) {
    if (e.name == entry.name) throw Error("env = " + entry.name + ": already registered");
  }
  if (entry.backends.empty()) throw Error("env = " + entry.name + ": no backends");
  for (const auto& b : entry.backends) {
    if (!b.make) throw Error("env = " + entry.name + ": backend " + b.name + " has no factory");
  }
  Table().push_back(std::move(entry));
  return true;
}

const EnvironmentEntry& FindEnvironment(const std::string& name) {
  for (const auto& e : Environments()) {
    if (e.name == name) return e;
  }
  throw Error("env = " + name + ": unknown (known: " + JoinComma(EnvironmentNames()) + ")");
}

std::string EnvironmentId(const std::string& name) {
  const EnvironmentEntry& e = FindEnvironment(name);
  return e.id.empty() ? e.name + "-v0" : e.id;
}

std::string ResolveEnvironmentName(const std::string& name_or_id) {
  const std::string prefix = "rkhs/";
  const std::string bare =
      name_or_id.rfind(prefix, 0) == 0 ? name_or_id.substr(prefix.size()) : name_or_id;
  std::vector<std::string> known;
  for (const auto& e : Environments()) {
    if (e.name == name_or_id) return e.name;
    const std::string id = EnvironmentId(e.name);
    if (id == bare) return e.name;
    known.push_back(e.name + " (" + id + ")");
  }
  throw Error("env = " + name_or_id + ": unknown (known: " + JoinComma(known) +
              "; an id may carry the namespace 'rkhs/')");
}

const EnvBackend& FindBackend(const std::string& name, const std::string& backend) {
  const EnvironmentEntry& entry = FindEnvironment(name);
  for (const auto& b : entry.backends) {
    if (b.name == backend) return b;
  }
  throw Error("backend = " + backend + ": not a backend of " + name + " (" +
              JoinComma(EnvironmentBackends(name)) + ")");
}

std::vector<std::string> EnvironmentNames() {
  std::vector<std::string> names;
  for (const auto& e : Environments()) names.push_back(e.name);
  return names;
}

std::vector<std::string> EnvironmentBackends(const std::string& name) {
  std::vector<std::string> names;
  for (const auto& b : FindEnvironment(name).backends) names.push_back(b.name);
  return names;
}

std::vector<base::FieldInfo> EnvironmentParameters(const std::string& name,
                                                   const std::string& backend) {
  const EnvironmentEntry& entry = FindEnvironment(name);
  const EnvBackend& b = FindBackend(name, backend);
  std::vector<base::FieldInfo> fields;
  for (const auto& field : entry.parameters.Fields()) {
    if (Reads(b, field.key)) fields.push_back(field);
  }
  return fields;
}

std::vector<std::pair<std::string, std::string>> ParameterValues(const std::string& name,
                                                                 const EnvOptions& options) {
  const std::string problem = CheckWithoutBuilding(name, options);
  if (!problem.empty()) throw Error(problem);
  const EnvironmentEntry& entry = FindEnvironment(name);
  const EnvBackend& b = FindBackend(name, options.backend);
  std::vector<std::pair<std::string, std::string>> out;
  for (auto& kv : entry.parameters.Values(options.parameters)) {
    if (Reads(b, kv.first)) out.push_back(std::move(kv));
  }
  return out;
}

std::vector<base::FieldInfo> EnvOptionFields(const std::string& name) {
  std::vector<base::FieldInfo> fields = EnvOptions::Schema().Fields();
  auto add = [&fields](const EnvironmentEntry& entry) {
    for (const auto& f : entry.parameters.Fields()) {
      const bool listed = std::any_of(fields.begin(), fields.end(),
                                      [&f](const base::FieldInfo& g) { return g.key == f.key; });
      if (!listed) fields.push_back(f);
    }
  };
  if (!name.empty()) {
    add(FindEnvironment(name));
  } else {
    for (const auto& entry : Environments()) add(entry);
  }
  return fields;
}

// ---- options
// -------------------------------------------------------------------------------------

EnvOptions& EnvOptions::Set(const std::string& key, std::string text) {
  if (Schema().Has(key)) {
    Schema().Set(*this, key, text);
  } else {
    parameters[key] = std::move(text);
  }
  return *this;
}

const base::OptionSchema<EnvOptions>& EnvOptions::Schema() {
  using O = EnvOptions;
  static const auto schema =
      base::OptionSchema<O>()
          .Add("backend", &O::backend,
               "physics: analytic (Gymnasium's equations) or box2d (Box2D 2.4)")
          .Add("max_episode_steps", &O::max_episode_steps,
               "TimeLimit length: -1 the registered default, 0 none (the raw environment)",
               base::InRange(-1, limits::kEpisodeSteps));
  return schema;
}

bool EnvOptions::IsValid(const std::string& name, std::string* why) const {
  const std::string problem = CheckWithoutBuilding(name, *this);
  if (!problem.empty()) return internal::Fail(why, problem);
  try {
    (void)FindBackend(name, backend).make(parameters);
  } catch (const Error& e) {
    return internal::Fail(why, e.what());
  }
  return true;
}

// ---- the factory
// ---------------------------------------------------------------------------------

std::unique_ptr<rl::Environment> MakeEnvironment(const std::string& name,
                                                 const EnvOptions& options) {
  const std::string problem = CheckWithoutBuilding(name, options);
  if (!problem.empty()) throw Error(problem);
  const EnvironmentEntry& entry = FindEnvironment(name);
  std::unique_ptr<rl::Environment> env =
      FindBackend(name, options.backend).make(options.parameters);
  const int limit =
      options.max_episode_steps < 0 ? entry.max_episode_steps : options.max_episode_steps;
  if (limit > 0) return std::make_unique<rl::TimeLimit>(std::move(env), limit);
  return env;
}

}  // namespace rkhs::envs
