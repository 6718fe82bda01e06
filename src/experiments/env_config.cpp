// The [env] table of the experiment kinds (env_config.hpp); moved here from the ppo kind so
// that every kind that trains on an environment reads it the same way.
#include "env_config.hpp"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include "config_fields.hpp"
#include "rkhs/base/error.hpp"
#include "rkhs/base/options.hpp"

namespace rkhs::experiments::env_config {

using config::NodeText;

namespace {
// The field `key` of some registered environment's [env] keys, or nullptr.
const base::FieldInfo* EnvField(const std::vector<base::FieldInfo>& fields,
                                const std::string& key) {
  for (const auto& f : fields) {
    if (f.key == key) return &f;
  }
  return nullptr;
}

// The kind of [env] key `key` (the environments' schemas).
base::ValueKind EnvKind(const std::string& key) {
  const std::vector<base::FieldInfo> fields = envs::EnvOptionFields();
  const base::FieldInfo* f = EnvField(fields, key);
  RKHS_CHECK(f != nullptr, "not an [env] key: " + key);
  return f->kind;
}

// An integer field's text as a TOML integer (int64; a uint64 beyond its range, a huge arm_seed,
// keeps its bits).
std::int64_t TomlInteger(const std::string& text) {
  try {
    return std::stoll(text);
  } catch (const std::out_of_range&) {
    return static_cast<std::int64_t>(std::stoull(text));
  }
}

}  // namespace

// Environment keys: [env] name, and the keys of every registered environment.
std::vector<std::string> EnvKeys() {
  std::vector<std::string> keys = {"name"};
  for (const base::FieldInfo& f : envs::EnvOptionFields()) keys.push_back(f.key);
  return keys;
}

// Sets EnvOptions field `key` from the TOML value at `path`, checking the TOML type against the
// field's kind (an integer field takes only integers, a boolean only true / false, a real any
// number, a list a list of numbers).
void SetEnvOption(envs::EnvOptions& env, const std::string& key, const std::string& path,
                  const toml::node& node) {
  std::string text;
  switch (EnvKind(key)) {
    case base::ValueKind::kInteger: {
      const auto v = node.as_integer();
      if (!v)
        throw Error("config key '" + path + "' = " + NodeText(path, node) +
                    ": expected an integer");
      text = std::to_string(v->get());
      break;
    }
    case base::ValueKind::kBool: {
      const auto v = node.as_boolean();
      if (!v) throw Error("config key '" + path + "': expected true or false");
      text = v->get() ? "true" : "false";
      break;
    }
    case base::ValueKind::kReal: {
      const auto v = node.value<double>();
      if (!v) throw Error("config key '" + path + "': expected a number");
      text = base::FormatReal(*v);
      break;
    }
    case base::ValueKind::kRealList: {
      const toml::array* a = node.as_array();
      if (!a) throw Error("config key '" + path + "': expected a list of numbers");
      text.assign(1, '[');
      for (const auto& x : *a) {
        const auto v = x.value<double>();
        if (!v) throw Error("config key '" + path + "': expected numbers");
        if (text.size() > 1) text.append(", ");
        text.append(base::FormatReal(*v));
      }
      text += "]";
      break;
    }
    case base::ValueKind::kText:
    case base::ValueKind::kChoice:
      text = NodeText(path, node);
      break;
  }
  try {
    env.Set(key, text);
  } catch (const Error& e) {
    throw Error("config key '" + path + "': " + e.what());
  }
}

// The resolved [env] table: name, backend and max_episode_steps always, the keys the
// environment records (the bandit's arms) always, every other key when it differs from its
// default; each with the TOML type of its kind.
toml::table ResolvedEnvTable(const std::string& name, const envs::EnvOptions& env) {
  const envs::EnvironmentEntry& entry = envs::FindEnvironment(name);
  const std::vector<base::FieldInfo> fields = envs::EnvOptionFields(name);
  auto values = envs::EnvOptions::Schema().Values(env);
  for (auto& kv : envs::ParameterValues(name, env)) values.push_back(std::move(kv));
  toml::table t{{"name", name}};
  for (const auto& [key, text] : values) {
    const base::FieldInfo& f = *EnvField(fields, key);
    const bool recorded = f.key == "backend" || f.key == "max_episode_steps" ||
                          std::find(entry.recorded_keys.begin(), entry.recorded_keys.end(),
                                    f.key) != entry.recorded_keys.end();
    if (!recorded && text == f.default_text) continue;
    switch (f.kind) {
      case base::ValueKind::kInteger:
        t.insert(f.key, TomlInteger(text));
        break;
      case base::ValueKind::kBool:
        t.insert(f.key, text == "true");
        break;
      case base::ValueKind::kReal:
        t.insert(f.key, std::stod(text));
        break;
      case base::ValueKind::kRealList: {
        toml::array a;
        std::istringstream items(text.substr(1, text.size() - 2));  // "[a, b, ...]"
        for (std::string item; std::getline(items, item, ',');) a.push_back(std::stod(item));
        t.insert(f.key, a);
        break;
      }
      case base::ValueKind::kText:
      case base::ValueKind::kChoice:
        t.insert(f.key, text);
        break;
    }
  }
  return t;
}

bool ReadEnvLeaf(const std::string& path, const toml::node& node, std::string& name,
                 envs::EnvOptions& env) {
  if (path.rfind("env.", 0) != 0) return false;
  const std::string key = path.substr(4);
  if (key == "name") {
    name = NodeText(path, node);
  } else if (EnvField(envs::EnvOptionFields(), key) != nullptr) {
    SetEnvOption(env, key, path, node);
  } else {
    std::string known;
    for (const auto& k : EnvKeys()) known += (known.empty() ? "" : ", ") + k;
    throw Error("config key '" + path + "': unknown (the [env] keys are " + known + ")");
  }
  return true;
}

void CheckEnv(const std::string& name, const envs::EnvOptions& env) {
  if (name.empty())
    throw Error("config: missing [env] name (" + base::JoinAlternatives(envs::EnvironmentNames()) +
                ")");
  // MakeEnvironment validates the name, backend and options, naming the field.
  try {
    (void)envs::MakeEnvironment(name, env);
  } catch (const Error& e) {
    throw Error(std::string("config [env]: ") + e.what());
  }
}

}  // namespace rkhs::experiments::env_config
