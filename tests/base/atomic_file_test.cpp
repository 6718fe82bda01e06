// rkhs::base::WriteFileAtomically: a regular file (or nothing) is replaced all at once; a symbolic
// link, a directory or a FIFO is refused before anything is written; a write error (here: the
// file-size limit RLIMIT_FSIZE, so no device node is ever written) is reported and leaves neither
// a partial target nor a temporary behind.
#include "rkhs/base/atomic_file.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "testing/errors.hpp"
#include "testing/temp_dir.hpp"

namespace rkhs {
namespace atomic_file_test {

namespace fs = std::filesystem;
using testing::ErrorOf;

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Every entry of `dir` except those named in `keep`: what a failed write must not leave behind.
int EntriesBesides(const fs::path& dir, std::initializer_list<std::string> keep) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    bool kept = false;
    for (const auto& k : keep) kept = kept || e.path().filename() == k;
    if (!kept) ++n;
  }
  return n;
}

TEST(AtomicFile, WritesNewAndReplacesRegularFiles) {
  testing::TempDir dir("atomic");
  const std::string path = dir.File("out.txt");
  base::WriteTextAtomically(path, "first\n");
  EXPECT_EQ(Slurp(path), "first\n");
  base::WriteTextAtomically(path, "second\n");
  EXPECT_EQ(Slurp(path), "second\n");
  EXPECT_EQ(EntriesBesides(dir.path(), {"out.txt"}), 0);
}

TEST(AtomicFile, RefusesASymbolicLinkAndLeavesItAndItsTarget) {
  testing::TempDir dir("atomic");
  const std::string target = dir.File("target.txt");
  base::WriteTextAtomically(target, "target\n");
  fs::create_symlink("target.txt", dir.path() / "link.txt");
  const std::string e =
      ErrorOf([&] { base::WriteTextAtomically(dir.File("link.txt"), "x", "--output"); });
  EXPECT_NE(e.find("--output '" + dir.File("link.txt") + "' is a symbolic link"), std::string::npos)
      << e;
  EXPECT_TRUE(fs::is_symlink(dir.path() / "link.txt"));
  EXPECT_EQ(Slurp(target), "target\n");
  // A dangling link is refused as well (following it would create a file elsewhere).
  fs::create_symlink("nowhere.txt", dir.path() / "dangling.txt");
  EXPECT_NE(ErrorOf([&] {
              base::WriteTextAtomically(dir.File("dangling.txt"), "x");
            }).find("symbolic link"),
            std::string::npos);
  EXPECT_FALSE(fs::exists(dir.path() / "nowhere.txt"));
  EXPECT_EQ(EntriesBesides(dir.path(), {"target.txt", "link.txt", "dangling.txt"}), 0);
}

TEST(AtomicFile, RefusesADirectoryAndAFifoWithOneLine) {
  testing::TempDir dir("atomic");
  fs::create_directory(dir.path() / "sub");
  const std::string e =
      ErrorOf([&] { base::WriteTextAtomically(dir.File("sub"), "x", "--output"); });
  EXPECT_EQ(e, "--output '" + dir.File("sub") + "' is a directory; give a file name");
  EXPECT_TRUE(fs::is_empty(dir.path() / "sub"));
  ASSERT_EQ(::mkfifo(dir.File("fifo").c_str(), 0600), 0);
  // Refused from lstat alone: opening the FIFO would block this test.
  EXPECT_NE(ErrorOf([&] { base::WriteTextAtomically(dir.File("fifo"), "x"); }).find("is a FIFO"),
            std::string::npos);
  EXPECT_TRUE(fs::is_fifo(dir.path() / "fifo"));
  EXPECT_EQ(EntriesBesides(dir.path(), {"sub", "fifo"}), 0);
}

TEST(AtomicFile, AMissingFolderIsNamed) {
  testing::TempDir dir("atomic");
  const std::string e =
      ErrorOf([&] { base::WriteTextAtomically(dir.File("no/out.txt"), "x", "--output"); });
  EXPECT_NE(e.find("its folder '" + dir.File("no") + "' does not exist"), std::string::npos) << e;
  base::WriteTextAtomically(dir.File("file"), "x");
  const std::string f = ErrorOf([&] { base::WriteTextAtomically(dir.File("file/out.txt"), "x"); });
  EXPECT_NE(f.find("is not a folder"), std::string::npos) << f;
}

TEST(AtomicFile, AReadOnlyFolderIsReported) {
  if (::geteuid() == 0) GTEST_SKIP() << "root writes into read-only folders; run as a user to test";
  testing::TempDir dir("atomic");
  fs::create_directory(dir.path() / "ro");
  fs::permissions(dir.path() / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  const std::string e =
      ErrorOf([&] { base::WriteTextAtomically((dir.path() / "ro" / "x").string(), "x"); });
  EXPECT_NE(e.find("cannot create the temporary"), std::string::npos) << e;
  EXPECT_NE(e.find("Permission denied"), std::string::npos) << e;
}

// The write(2) fails part-way (EFBIG under a 100-byte file-size limit): the error says so, the
// old content of the target survives, and the temporary is gone.
TEST(AtomicFile, AFailedWriteIsReportedAndLeavesNothingBehind) {
  testing::TempDir dir("atomic");
  const std::string path = dir.File("out.txt");
  base::WriteTextAtomically(path, "old\n");
  rlimit old_limit{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old_limit), 0);
  const auto old_handler = ::signal(SIGXFSZ, SIG_IGN);  // EFBIG instead of the signal
  rlimit small = old_limit;
  small.rlim_cur = 100;
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &small), 0);
  const std::string e =
      ErrorOf([&] { base::WriteTextAtomically(path, std::string(1000, 'x'), "--output"); });
  ::setrlimit(RLIMIT_FSIZE, &old_limit);
  ::signal(SIGXFSZ, old_handler);
  EXPECT_NE(e.find("--output '" + path + "': write failed: File too large"), std::string::npos)
      << e;
  EXPECT_EQ(Slurp(path), "old\n");
  EXPECT_EQ(EntriesBesides(dir.path(), {"out.txt"}), 0);
}

TEST(AtomicFile, AThrowingWriterLeavesNothing) {
  testing::TempDir dir("atomic");
  const std::string path = dir.File("out.txt");
  EXPECT_THROW(base::WriteFileAtomically(path,
                                         [](std::ostream& out) {
                                           out << "partial";
                                           throw std::runtime_error("formatter failed");
                                         }),
               std::runtime_error);
  EXPECT_EQ(EntriesBesides(dir.path(), {}), 0);
}

}  // namespace atomic_file_test
}  // namespace rkhs
