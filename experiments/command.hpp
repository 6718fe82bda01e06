// experiments/command.hpp — how subcommands of the `rkhs` program register themselves.
// Each experiments/cmd_*.cpp file defines one function that adds its subcommand to the
// CLI11 app and registers it with RKHS_REGISTER_COMMAND; main.cpp knows none of them.
#pragma once

#include <CLI/CLI.hpp>
#include <functional>
#include <memory>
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

/// A subcommand and the arguments its flags fill (AddCommand).
template <typename Args>
struct Command {
  CLI::App* app;
  std::shared_ptr<Args> args;
};

/// Adds the subcommand `name` of `parent` whose flags fill one Args and whose callback is
/// run(args): the Args is shared by the flags (CLI11 keeps pointers into it) and the callback,
/// and lives as long as the parser. Bind as `const auto [cmd, args] = AddCommand(...)` and add
/// the flags to `cmd` with targets in `*args`.
template <typename Args>
Command<Args> AddCommand(CLI::App* parent, const std::string& name, void (*run)(const Args&),
                         const std::string& description) {
  auto args = std::make_shared<Args>();
  CLI::App* app = parent->add_subcommand(name, description);
  app->callback([args, run] { run(*args); });
  return {app, args};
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
