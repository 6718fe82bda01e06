// rkhs::base::RunProgram / ProgramOutput: an argument vector reaches the program verbatim — no
// shell ever sees it, so quotes, semicolons and $(...) are plain characters (issue 33, item 1).
#include "rkhs/base/process.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "testing/temp_dir.hpp"

namespace rkhs {
namespace process_test {

TEST(Process, ArgumentsReachTheProgramVerbatim) {
  testing::TempDir dir("process");
  const std::string hostile = "x'; touch " + dir.File("PWNED") + "; '$(touch " +
                              dir.File("PWNED2") + ")`touch " + dir.File("PWNED3") + "`";
  const auto out = base::ProgramOutput({"printf", "%s|", hostile, "it's", "a b"});
  ASSERT_TRUE(out.has_value());
  EXPECT_EQ(*out, hostile + "|it's|a b|");
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "PWNED"));
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "PWNED2"));
  EXPECT_FALSE(std::filesystem::exists(dir.path() / "PWNED3"));
}

TEST(Process, ExitStatusSignalAndMissingProgram) {
  EXPECT_EQ(base::RunProgram({"true"}), 0);
  EXPECT_EQ(base::RunProgram({"false"}), 1);
  EXPECT_EQ(base::RunProgram({"sh", "-c", "exit 7"}), 7);
  EXPECT_EQ(base::RunProgram({"sh", "-c", "kill -TERM $$"}), 128 + 15);
  EXPECT_EQ(base::RunProgram({"/nonexistent/program"}, base::ChildOutput::kDiscard), -1);
  EXPECT_EQ(base::RunProgram({"no-such-program-rkhs-test"}, base::ChildOutput::kDiscard), -1);
  EXPECT_FALSE(base::ProgramOutput({"false"}).has_value());
  EXPECT_EQ(base::ProgramOutput({"printf", "abcdef"}, 3).value_or("?"), "abc");
}

}  // namespace process_test
}  // namespace rkhs
