// testing/run_rkhs.hpp — runs the built `rkhs` program for CLI tests: the one helper every CLI
// test uses (tests/experiments/*cli*_test.cpp).
#pragma once

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace rkhs::testing {

struct CliResult {
  int code = -1;       ///< exit status; -1 if a signal ended it
  std::string output;  ///< stdout and stderr
};

/// Runs `<prefix> build/rkhs <args> 2>&1` through /bin/sh (the test writes the quoting of
/// `args`); `prefix` may set variables, `cd`, or `ulimit` first (e.g. "cd /tmp/x &&").
inline CliResult RunRkhs(const std::string& args, const std::string& prefix = "") {
  const std::string cmd = prefix + " " + std::string(RKHS_BINARY_DIR) + "/rkhs " + args + " 2>&1";
  CliResult r;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), pipe) != nullptr) r.output += buf.data();
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace rkhs::testing
