// rkhs::base input bounds (base/input_file.hpp): directories, oversized files and streams, long
// lines and deep JSON are refused in one line naming the file, before they can exhaust memory
// or the stack (issue 33, items 5, 8, 13).
#include "rkhs/base/input_file.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "testing/errors.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs {
namespace input_file_test {

using testing::ErrorOf;

TEST(InputFile, DirectoriesMissingAndOversizedFilesAreRefused) {
  testing::TempDir dir("input_file");
  EXPECT_EQ(ErrorOf([&] { base::CheckInputFile(dir.path().string(), "case"); }),
            "case '" + dir.path().string() + "': is a directory, not a file");
  EXPECT_EQ(ErrorOf([&] { base::CheckInputFile(dir.File("none"), "case"); }),
            "case '" + dir.File("none") + "': no such file");
  std::ofstream(dir.File("ten")) << "0123456789";
  EXPECT_EQ(ErrorOf([&] { base::ReadInputFile(dir.File("ten"), "case", 9); }),
            "case '" + dir.File("ten") + "': 10 bytes, more than the limit of 9 bytes");
  EXPECT_EQ(base::ReadInputFile(dir.File("ten"), "case", 10), "0123456789");
  // A device has no size: it is read up to the limit, then refused.
  EXPECT_EQ(ErrorOf([&] { base::ReadInputFile("/dev/zero", "case", 1 << 20); }),
            "case '/dev/zero': more than the limit of 1 MiB");
}

TEST(InputFile, LinesAreBounded) {
  std::istringstream in("ab\n" + std::string(10, 'x') + "\nlast");
  std::string line;
  ASSERT_TRUE(base::ReadLineBounded(in, line, "f.csv", 1, 10));
  EXPECT_EQ(line, "ab");
  ASSERT_TRUE(base::ReadLineBounded(in, line, "f.csv", 2, 10));
  EXPECT_EQ(line, std::string(10, 'x'));
  ASSERT_TRUE(base::ReadLineBounded(in, line, "f.csv", 3, 10));
  EXPECT_EQ(line, "last");
  EXPECT_FALSE(base::ReadLineBounded(in, line, "f.csv", 4, 10));
  std::istringstream longer(std::string(11, 'y'));
  EXPECT_EQ(ErrorOf([&] { base::ReadLineBounded(longer, line, "f.csv", 7, 10); }),
            "f.csv:7: line longer than 10 bytes");
}

TEST(InputFile, JsonDepthIsBoundedAndStringsDoNotCount) {
  EXPECT_NO_THROW(base::CheckJsonDepth(std::string(64, '[') + std::string(64, ']'), "a.json"));
  EXPECT_EQ(
      ErrorOf([] { base::CheckJsonDepth(std::string(65, '[') + std::string(65, ']'), "a.json"); }),
      "a.json: JSON nested deeper than 64 levels (arrays and objects)");
  EXPECT_NO_THROW(base::CheckJsonDepth("{\"k\": \"" + std::string(1000, '[') + "\\\"[\"}", "b"));
  EXPECT_THROW(base::CheckJsonDepth(std::string(60000, '{'), "c"), Error);
}

}  // namespace input_file_test
}  // namespace rkhs
