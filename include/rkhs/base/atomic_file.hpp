// rkhs/base/atomic_file.hpp — the one way the toolkit writes a file: all or nothing.
//
// PATH may be absent or a regular file; anything else (a symbolic link, a directory, a FIFO, a
// device node) is refused before a byte is written, and checked again before the rename. The
// content is formatted in memory, written to a temporary sibling `PATH.tmp-<pid>` (unique per
// process, so two processes writing the same path do not mix their bytes) with every write(2)
// and the close(2) checked, and only then renamed over PATH (atomic on POSIX within one file
// system). On any failure the temporary is removed and rkhs::Error names `what` and the path: no
// half-written file is ever left behind.
#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace rkhs::base {

/// Throws rkhs::Error naming `what` and PATH unless PATH is absent or a regular file (lstat: a
/// symbolic link is refused, not followed). For checks before any work is done.
void CheckReplaceable(const std::string& path, const std::string& what = "file");

/// Writes PATH through `write` (which streams the content) atomically, as described above.
/// `what` names the file in error messages ("transitions file", "--output"). Rethrows what
/// `write` throws, after removing the temporary.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write,
                         const std::string& what = "file");

/// WriteFileAtomically with a string as the content.
void WriteTextAtomically(const std::string& path, const std::string& text,
                         const std::string& what = "file");

}  // namespace rkhs::base
