// src/experiments/env_config.hpp (private) — the [env] table of every experiment kind that
// trains on an environment (ppo, ppo-clip, ...): reading its leaves with their TOML types
// checked, validating them through the registry, and the resolved table written to config.toml.
#pragma once

#include <toml++/toml.h>

#include <string>
#include <vector>

#include "rkhs/envs/registry.hpp"

namespace rkhs::experiments::env_config {

/// [env] name when a kind that requires an environment gets none: the default
/// `--print-defaults` shows.
inline constexpr const char* kDefaultEnvName = "cartpole";
/// [env] name and the keys of every registered environment (envs::EnvOptionFields()).
std::vector<std::string> EnvKeys();
/// Sets [env] key `key` (EnvOptions::Set) from the TOML value at `path`, checking the TOML type
/// against the key's kind; rkhs::Error names `path`.
void SetEnvOption(envs::EnvOptions& env, const std::string& key, const std::string& path,
                  const toml::node& node);
/// Consumes a config leaf under "env." (env.name into `name`, the rest into `env`): true when
/// `path` is an [env] key; an unknown [env] key throws rkhs::Error listing the known ones.
bool ReadEnvLeaf(const std::string& path, const toml::node& node, std::string& name,
                 envs::EnvOptions& env);
/// Throws rkhs::Error "config: missing [env] name (...)" or "config [env]: ..." unless the
/// registry builds environment `name` with `env`.
void CheckEnv(const std::string& name, const envs::EnvOptions& env);
/// The resolved [env] table: name, backend and max_episode_steps always, the keys the
/// environment records always, every other key when it differs from its default.
toml::table ResolvedEnvTable(const std::string& name, const envs::EnvOptions& env);

}  // namespace rkhs::experiments::env_config
