// The rkhs program's usage errors: one format ("rkhs: error: ...") and exit code 2 for every
// usage error, whether CLI11 or the toolkit finds it; help and version still exit 0.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace {

struct Result {
  int code = -1;
  std::string output;  // stdout and stderr
};

Result RunRkhs(const std::string& args) {
  const std::string cmd = std::string(RKHS_BINARY_DIR) + "/rkhs " + args + " 2>&1";
  Result r;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  while (fgets(buf.data(), buf.size(), pipe) != nullptr) r.output += buf.data();
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TEST(Cli, UsageErrorsHaveOneFormatAndExitCodeTwo) {
  const Result unknown = RunRkhs("bogus");
  EXPECT_EQ(unknown.code, 2);
  EXPECT_EQ(unknown.output.rfind("rkhs: error: unknown subcommand 'bogus' (known: ", 0), 0u)
      << unknown.output;
  for (const char* args : {"", "fit-q", "fit-q --data", "run --threads x",
                           "env trace --env cartpole --state=1 --actions 0"}) {
    const Result r = RunRkhs(args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.output;
    EXPECT_EQ(r.output.rfind("rkhs: error: ", 0), 0u) << args << ": " << r.output;
  }
  EXPECT_EQ(RunRkhs("--help").code, 0);
  EXPECT_EQ(RunRkhs("fit-q --help").code, 0);
  const Result version = RunRkhs("--version");
  EXPECT_EQ(version.code, 0);
  EXPECT_FALSE(version.output.empty());
}

}  // namespace
