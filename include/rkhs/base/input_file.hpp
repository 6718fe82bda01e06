// rkhs/base/input_file.hpp — the one way the toolkit reads an input file: bounded.
//
// Every file a user names (a config, a transitions CSV, a tabular case, a theta file, a sidecar)
// is checked before it is read: a directory is refused as "is a directory", a regular file above
// the size limit is refused by its size, and a device or pipe (e.g. /dev/zero) is read only up
// to the limit. CSV lines are bounded too, and JSON nesting is bounded before it is parsed, so
// no input can exhaust memory or the stack. The limits are stated in docs/cli.md.
#pragma once

#include <cstddef>
#include <cstdint>
#include <istream>
#include <string>
#include <string_view>

namespace rkhs::base {

/// The largest file read whole (configs, JSON cases, theta files, sidecars): 256 MiB.
inline constexpr std::uintmax_t kMaxInputFileBytes = std::uintmax_t{256} << 20;
/// The largest transitions CSV (read line by line): 1 GiB.
inline constexpr std::uintmax_t kMaxCsvFileBytes = std::uintmax_t{1} << 30;
/// The most files one transitions pattern (`--data 'shards/part-*.csv'`) may name.
inline constexpr std::size_t kMaxShardFiles = 100000;
/// The longest CSV line: 4 MiB (65536 probability columns of 17-digit numbers fit).
inline constexpr std::size_t kMaxCsvLineBytes = std::size_t{4} << 20;
/// The deepest nesting of arrays and objects in a JSON input.
inline constexpr int kMaxJsonDepth = 64;

/// Throws rkhs::Error "<what> '<path>': ..." unless PATH can be opened for reading and is not a
/// directory; a regular file must be at most max_bytes long.
void CheckInputFile(const std::string& path, const std::string& what,
                    std::uintmax_t max_bytes = kMaxInputFileBytes);

/// The content of PATH (CheckInputFile first); a stream that holds more than max_bytes (a device,
/// a pipe) is refused once that many bytes are read.
std::string ReadInputFile(const std::string& path, const std::string& what,
                          std::uintmax_t max_bytes = kMaxInputFileBytes);

/// std::getline with a bound: reads the next line (without its '\n') into `line`; false at the
/// end of the input. Throws rkhs::Error "<source>:<line_no>: line longer than N bytes" once a
/// line exceeds max_bytes (nothing beyond that is buffered).
bool ReadLineBounded(std::istream& in, std::string& line, const std::string& source, int line_no,
                     std::size_t max_bytes = kMaxCsvLineBytes);

/// Throws rkhs::Error "<source>: JSON nested deeper than N levels" if the arrays and objects of
/// `text` nest deeper than max_depth (brackets inside strings do not count). Cheap (one pass);
/// for use before a recursive parser or a recursive walk sees the text.
void CheckJsonDepth(std::string_view text, const std::string& source,
                    int max_depth = kMaxJsonDepth);

}  // namespace rkhs::base
