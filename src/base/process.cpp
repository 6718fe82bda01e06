#include "rkhs/base/process.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>

#include "rkhs/base/error.hpp"

extern char** environ;

namespace rkhs::base {
namespace {

// Starts argv with the given file actions; the child's pid, or -1.
pid_t Spawn(const std::vector<std::string>& argv, const posix_spawn_file_actions_t* actions) {
  RKHS_CHECK(!argv.empty(), "RunProgram: empty argument vector");
  std::vector<char*> args;
  args.reserve(argv.size() + 1);
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  if (::posix_spawnp(&pid, args[0], actions, nullptr, args.data(), environ) != 0) return -1;
  return pid;
}

int Wait(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

}  // namespace

int RunProgram(const std::vector<std::string>& argv, ChildOutput output) {
  posix_spawn_file_actions_t actions;
  if (::posix_spawn_file_actions_init(&actions) != 0) return -1;
  if (output == ChildOutput::kDiscard) {
    ::posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    ::posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  }
  const pid_t pid = Spawn(argv, &actions);
  ::posix_spawn_file_actions_destroy(&actions);
  return pid < 0 ? -1 : Wait(pid);
}

std::optional<std::string> ProgramOutput(const std::vector<std::string>& argv,
                                         std::size_t max_bytes) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return std::nullopt;
  posix_spawn_file_actions_t actions;
  if (::posix_spawn_file_actions_init(&actions) != 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return std::nullopt;
  }
  ::posix_spawn_file_actions_adddup2(&actions, fds[1], STDOUT_FILENO);
  ::posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
  const pid_t pid = Spawn(argv, &actions);
  ::posix_spawn_file_actions_destroy(&actions);
  ::close(fds[1]);
  if (pid < 0) {
    ::close(fds[0]);
    return std::nullopt;
  }
  std::string out;
  char buf[4096];
  for (;;) {
    const ssize_t r = ::read(fds[0], buf, sizeof buf);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    const std::size_t take =
        std::min<std::size_t>(static_cast<std::size_t>(r), max_bytes - out.size());
    out.append(buf, take);
    // Past the cap the rest is read and dropped, so the child never blocks on a full pipe.
  }
  ::close(fds[0]);
  if (Wait(pid) != 0) return std::nullopt;
  return out;
}

}  // namespace rkhs::base
