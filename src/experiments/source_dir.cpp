// SourceDir(): the one compilation that carries the source folder's absolute path in its flags
// (RKHS_SOURCE_DIR, src/CMakeLists.txt), so that every other compilation is the same in another
// copy of the tree (the packaging test's pip build hits the compiler cache on them) and the
// files that need the path stay in their unity batches.
#include "rkhs/experiments/runner.hpp"

namespace rkhs::experiments {

std::string SourceDir() { return RKHS_SOURCE_DIR; }

}  // namespace rkhs::experiments
