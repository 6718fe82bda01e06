// kind_run.hpp — one run of an experiment kind through its driver, shared by the kind tests of
// the experiments executables (experiments_tests and experiments_slow_tests): the config of a
// kind's test run, and that config resolved and executed in a folder.
#pragma once

#include <gtest/gtest.h>
#include <toml++/toml.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "rkhs/experiments/experiment_kind.hpp"
#include "testing/errors.hpp"

namespace rkhs::experiments::kind_testing {

/// The config of a test run of the kind `kind`: its [experiment] table opened with
/// `kind = "<kind>"` and `name = "t"`, then `rest` (TOML text, which may go on with more
/// [experiment] keys such as seed before its own tables).
inline toml::table KindConfig(const std::string& kind, const std::string& rest) {
  return toml::parse("[experiment]\nkind = \"" + kind + "\"\nname = \"t\"\n" + rest);
}

/// The sample-complexity tables both of its kind tests use: a Matern-3/2 kernel of bandwidth 0.2
/// under the Sobolev rate with lambda_scale 1e-4, kernel gradient descent off (TOML text).
inline constexpr const char* kSobolevMatern32Tables = R"(
[kernel]
type = "matern32"
bandwidth = 0.2
[rate]
regime = "sobolev"
lambda_scale = 1e-4
[kgd]
enabled = false
)";

/// A run of a kind: the config its driver resolved and the summary its execution returned.
struct KindRun {
  toml::table resolved;
  nlohmann::json summary;
};

/// `config` resolved by `kind`'s driver and executed into `run_dir`.
inline KindRun ResolveAndExecute(const ExperimentKind& kind, const toml::table& config,
                                 const std::filesystem::path& run_dir) {
  KindRun run;
  run.resolved = kind.driver.resolve(config);
  run.summary = kind.driver.execute(run.resolved, run_dir);
  return run;
}

/// Expects a training run's summary to say it completed `iterations` iterations of `env_steps`
/// environment steps in all.
inline void ExpectCompleted(const nlohmann::json& summary, int env_steps, int iterations) {
  EXPECT_EQ(summary.at("env_steps").get<int>(), env_steps);
  EXPECT_EQ(summary.at("iterations").get<int>(), iterations);
  EXPECT_EQ(summary.at("training_status").get<std::string>(), "completed");
}

/// Expects `kind`'s driver to refuse KindConfig(kind name, rest) with a message containing
/// `needle` (the message is printed when it does not).
inline void ExpectRefused(const ExperimentKind& kind, const std::string& rest,
                          const std::string& needle) {
  const toml::table config = KindConfig(kind.name, rest);
  const std::string message = rkhs::testing::ErrorOf([&] { kind.driver.resolve(config); });
  EXPECT_NE(message.find(needle), std::string::npos) << message;
}

}  // namespace rkhs::experiments::kind_testing
