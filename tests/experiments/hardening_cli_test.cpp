// Issue 33 ("Hardening"): the rkhs program on hostile input — each test fails on the code before
// the fix. Bad input gets one line naming the flag or field; bounds are checked before
// allocating; nothing incomplete is published.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "testing/run_rkhs.hpp"
#include "testing/temp_dir.hpp"

namespace {

namespace fs = std::filesystem;
using rkhs::testing::CliResult;
using rkhs::testing::RunRkhs;

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteFile(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

// Item 1: `rkhs plot` passes the folder to the interpreter as one argument, never through a
// shell: a folder named `x'; touch PWNED; '` runs nothing, and it (and `it's`) arrive verbatim.
TEST(HardeningCli, PlotRunsNoShellAndPassesTheFolderVerbatim) {
  rkhs::testing::TempDir dir("hardening");
  // A stand-in interpreter: "imports matplotlib" (-c) and records the arguments of the plot call.
  const std::string fake = dir.File("fake-python");
  WriteFile(fake, "#!/bin/sh\n[ \"$1\" = -c ] && exit 0\nfor a in \"$@\"; do printf '%s\\n' \"$a\"; "
                  "done > \"$(dirname \"$0\")/args.txt\"\n");
  fs::permissions(fake, fs::perms::owner_all);
  for (const std::string name : {"x'; touch PWNED; '", "it's"}) {
    fs::create_directory(dir.path() / name);
    fs::remove(dir.path() / "args.txt");
    const std::string quoted = "\"" + name + "\"";  // for the test's own shell
    const CliResult r = RunRkhs("plot " + quoted, "cd " + dir.path().string() +
                                                       " && RKHS_PYTHON=" + fake);
    EXPECT_EQ(r.code, 0) << r.output;
    EXPECT_FALSE(fs::exists(dir.path() / "PWNED")) << "the folder name ran as a command";
    const std::string args = Slurp(dir.File("args.txt"));
    EXPECT_NE(args.find("\n--x\niteration\n--\n" + name + "\n"), std::string::npos) << args;
  }
}

}  // namespace
