// rkhs/base/atomic_file.hpp — the one way the toolkit writes a file: all or nothing.
//
// The content goes to a temporary sibling `PATH.tmp-<pid>` (unique per process, so two
// processes writing the same path do not mix their bytes), the stream is checked after the last
// byte, and only then is it renamed over PATH (atomic on POSIX within one file system). On any
// failure the temporary is removed and rkhs::Error names `what` and the path: no half-written
// file is ever left behind.
#pragma once

#include <functional>
#include <ostream>
#include <string>

namespace rkhs::base {

/// Writes PATH through `write` (which streams the content) atomically, as described above.
/// `what` names the file in error messages ("transitions file", "--output"). Rethrows what
/// `write` throws, after removing the temporary.
void WriteFileAtomically(const std::string& path, const std::function<void(std::ostream&)>& write,
                         const std::string& what = "file");

/// WriteFileAtomically with a string as the content.
void WriteTextAtomically(const std::string& path, const std::string& text,
                         const std::string& what = "file");

}  // namespace rkhs::base
