// rkhs/base/limits.hpp — bounds every front end shares (the command line, configs, Python).
// Bounds of one reader live with it (base/input_file.hpp, base/transitions.hpp); the list of
// all of them is docs/cli.md, "Bounds".
#pragma once

namespace rkhs::base {

/// The most OpenMP threads any front end accepts (`--threads` of every command, `threads=` of
/// the Python functions): [0, kMaxThreads], 0 meaning the default. Beyond it libgomp fails to
/// create the threads after the work is done.
inline constexpr int kMaxThreads = 1024;

}  // namespace rkhs::base
