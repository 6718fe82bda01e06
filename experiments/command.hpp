// experiments/command.hpp — how subcommands of the `rkhs` program register themselves.
// Each experiments/cmd_*.cpp file defines one function that adds its subcommand to the
// CLI11 app and registers it with RKHS_REGISTER_COMMAND; main.cpp knows none of them.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <string>
#include <vector>

#include "rkhs/base/error.hpp"
#include "rkhs/base/limits.hpp"

namespace rkhs::cli {

/// Refuses `--threads` outside [0, base::kMaxThreads], naming the flag, before any work.
inline void CheckThreads(const std::string& flag, int threads) {
  if (threads < 0 || threads > base::kMaxThreads)
    throw Error(FieldValue(flag, threads) + ": must be in [0, " +
                std::to_string(base::kMaxThreads) + "]");
}

using CommandInstaller = std::function<void(CLI::App& app)>;

/// The installers of every subcommand linked into the program.
inline std::vector<CommandInstaller>& CommandInstallers() {
  static std::vector<CommandInstaller> installers;
  return installers;
}

inline bool RegisterCommand(CommandInstaller installer) {
  CommandInstallers().push_back(std::move(installer));
  return true;
}

}  // namespace rkhs::cli

#define RKHS_CLI_CONCAT_INNER(a, b) a##b
#define RKHS_CLI_CONCAT(a, b) RKHS_CLI_CONCAT_INNER(a, b)
#define RKHS_REGISTER_COMMAND(installer) \
  static const bool RKHS_CLI_CONCAT(rkhs_command_registered_, __LINE__) = \
      ::rkhs::cli::RegisterCommand(installer)
