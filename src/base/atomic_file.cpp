#include "rkhs/base/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <sstream>

#include "rkhs/base/error.hpp"

namespace rkhs::base {
namespace {

std::string ErrnoText(int err) { return std::strerror(err); }

// What lstat says PATH is, when it is not something a write may replace; "" when it is a regular
// file or does not exist.
std::string RefusalFor(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  const std::string folder =
      slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  // The temporary sibling is created in the folder: it must be writable (a read-only file
  // system, a folder without write permission), checked before any work is done.
  auto unwritable_folder = [&]() -> std::string {
    if (::access(folder.c_str(), W_OK) == 0) return "";
    return "cannot be written: its folder '" + folder + "' is not writable (" + ErrnoText(errno) +
           ")";
  };
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) {
    if (errno != ENOENT && errno != ENOTDIR) return "cannot inspect it: " + ErrnoText(errno);
    // Absent: its folder must exist.
    struct stat dir {};
    if (::stat(folder.c_str(), &dir) != 0)
      return "cannot be created: its folder '" + folder + "' " +
             (errno == ENOENT ? std::string("does not exist") : ErrnoText(errno));
    if (!S_ISDIR(dir.st_mode)) return "cannot be created: '" + folder + "' is not a folder";
    return unwritable_folder();
  }
  if (S_ISREG(st.st_mode)) return unwritable_folder();
  if (S_ISLNK(st.st_mode))
    return "is a symbolic link; refusing to replace the link (give the path of its target)";
  if (S_ISDIR(st.st_mode)) return "is a directory; give a file name";
  if (S_ISFIFO(st.st_mode)) return "is a FIFO, not a regular file; refusing to replace it";
  if (S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode))
    return "is a device, not a regular file; refusing to replace it";
  if (S_ISSOCK(st.st_mode)) return "is a socket, not a regular file; refusing to replace it";
  return "is not a regular file; refusing to replace it";
}

// Writes all of `bytes` to fd; false (errno set) on a short or failed write.
bool WriteAll(int fd, const std::string& bytes) {
  const char* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t w = ::write(fd, p, left);
    if (w < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    if (w == 0) {
      errno = EIO;
      return false;
    }
    p += w;
    left -= static_cast<std::size_t>(w);
  }
  return true;
}

}  // namespace

void CheckReplaceable(const std::string& path, const std::string& what) {
  const std::string why = RefusalFor(path);
  if (!why.empty()) throw Error(what + " '" + path + "' " + why);
}

void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write,
                         const std::string& what) {
  CheckReplaceable(path, what);
  // The content first: an exception of `write` leaves nothing on disk.
  std::ostringstream buffer;
  write(buffer);
  if (!buffer) throw Error(what + " '" + path + "': formatting the content failed");
  const std::string bytes = std::move(buffer).str();

  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  // O_NOFOLLOW: a symbolic link planted at the temporary's name is not written through.
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW | O_CLOEXEC, 0666);
  if (fd < 0)
    throw Error(what + " '" + path + "': cannot create the temporary " + tmp + ": " +
                ErrnoText(errno));
  auto fail = [&](const std::string& why) {
    ::unlink(tmp.c_str());
    throw Error(what + " '" + path + "': " + why);
  };
  if (!WriteAll(fd, bytes)) {
    const int err = errno;
    ::close(fd);
    fail("write failed: " + ErrnoText(err));
  }
  if (::close(fd) != 0) fail("write failed (on close): " + ErrnoText(errno));
  // Checked again just before the rename: the target may have changed while we wrote.
  const std::string why = RefusalFor(path);
  if (!why.empty()) fail(why);
  if (::rename(tmp.c_str(), path.c_str()) != 0)
    fail("cannot rename " + tmp + " to it: " + ErrnoText(errno));
}

void WriteTextAtomically(const std::string& path, const std::string& text,
                         const std::string& what) {
  WriteFileAtomically(
      path, [&](std::ostream& out) { out << text; }, what);
}

}  // namespace rkhs::base
