// rkhs/base/process.hpp — the one way the toolkit starts another program: an argument vector,
// never a shell command line.
//
// The program is started with posix_spawnp (PATH is searched when argv[0] has no '/'); every
// argument reaches it as one string, whatever quotes, spaces, semicolons or `$(...)` it holds,
// so a results folder named `x'; touch PWNED; '` is a folder name and nothing else. No shell
// is involved anywhere (std::system and popen are not used by the toolkit).
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace rkhs::base {

/// Where the child's standard output and error go.
enum class ChildOutput {
  kInherit,  ///< the parent's stdout and stderr
  kDiscard,  ///< /dev/null
};

/// Runs argv[0] with the arguments argv[1..] and waits for it. Returns its exit status (0-255),
/// 128 + the signal number if a signal ended it, or -1 if it could not be started (not found,
/// not executable). argv must not be empty.
int RunProgram(const std::vector<std::string>& argv, ChildOutput output = ChildOutput::kInherit);

/// Runs argv as RunProgram does (stderr discarded) and returns its standard output, at most
/// `max_bytes` of it; nullopt if it could not be started or did not exit with status 0.
std::optional<std::string> ProgramOutput(const std::vector<std::string>& argv,
                                         std::size_t max_bytes = 1 << 16);

}  // namespace rkhs::base
