#include "rkhs/base/input_file.hpp"

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fstream>

#include "rkhs/base/error.hpp"

namespace rkhs::base {
namespace {

std::string Bytes(std::uintmax_t n) {
  if (n % (std::uintmax_t{1} << 30) == 0) return std::to_string(n >> 30) + " GiB";
  if (n % (std::uintmax_t{1} << 20) == 0) return std::to_string(n >> 20) + " MiB";
  return std::to_string(n) + " bytes";
}

}  // namespace

void CheckInputFile(const std::string& path, const std::string& what, std::uintmax_t max_bytes) {
  const std::string name = what + " '" + Excerpt(path, 200) + "'";
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT || errno == ENOTDIR) throw Error(name + ": no such file");
    throw Error(name + ": cannot open: " + std::strerror(errno));
  }
  if (S_ISDIR(st.st_mode)) throw Error(name + ": is a directory, not a file");
  if (S_ISREG(st.st_mode) && static_cast<std::uintmax_t>(st.st_size) > max_bytes)
    throw Error(name + ": " + std::to_string(st.st_size) + " bytes, more than the limit of " +
                Bytes(max_bytes));
}

std::string ReadInputFile(const std::string& path, const std::string& what,
                          std::uintmax_t max_bytes) {
  CheckInputFile(path, what, max_bytes);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(what + " '" + Excerpt(path, 200) + "': cannot open");
  std::string text;
  char buf[1 << 16];
  while (in) {
    in.read(buf, sizeof buf);
    const std::streamsize got = in.gcount();
    if (got <= 0) break;
    if (text.size() + static_cast<std::size_t>(got) > max_bytes)
      throw Error(what + " '" + Excerpt(path, 200) + "': more than the limit of " +
                  Bytes(max_bytes));
    text.append(buf, static_cast<std::size_t>(got));
  }
  if (in.bad()) throw Error(what + " '" + Excerpt(path, 200) + "': read failed");
  return text;
}

bool ReadLineBounded(std::istream& in, std::string& line, const std::string& source, int line_no,
                     std::size_t max_bytes) {
  line.clear();
  std::streambuf* sb = in.rdbuf();
  if (sb == nullptr || !in.good()) return false;
  for (;;) {
    const int c = sb->sbumpc();
    if (c == std::char_traits<char>::eof()) {
      in.setstate(std::ios::eofbit);
      return !line.empty();
    }
    if (c == '\n') return true;
    if (line.size() >= max_bytes)
      throw Error(source + ":" + std::to_string(line_no) + ": line longer than " +
                  Bytes(max_bytes));
    line.push_back(static_cast<char>(c));
  }
}

void CheckJsonDepth(std::string_view text, const std::string& source, int max_depth) {
  int depth = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\')
        ++i;
      else if (c == '"')
        in_string = false;
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > max_depth)
        throw Error(source + ": JSON nested deeper than " + std::to_string(max_depth) +
                    " levels (arrays and objects)");
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
}

}  // namespace rkhs::base
