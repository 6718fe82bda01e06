# Sourced by run-tests.sh and run-main.sh: how the project is built (docs/developer_guide.md,
# "Build time"). Every value can be overridden from the environment.
#
# New build folders use Ninja (CMake reads CMAKE_GENERATOR only when it creates a build folder;
# an existing one keeps its generator). When ccache is installed it caches every compilation:
# paths under the source folder are hashed relative to the build folder (CCACHE_BASEDIR), so the
# same compilation in another copy of the tree — the packaging test's `pip install` of a copy of
# the sources, which builds the whole library again — is a cache hit; the precompiled headers
# need CCACHE_SLOPPINESS's pch_defines and time_macros (ccache's manual, "Precompiled headers").
# CCACHE_DEPEND: depend mode takes the headers from the compiler's own -MD file instead of
# running the preprocessor once more on every miss (a fresh machine's build is all misses).
if command -v ninja >/dev/null 2>&1; then
  export CMAKE_GENERATOR="${CMAKE_GENERATOR:-Ninja}"
fi
if command -v ccache >/dev/null 2>&1; then
  export CMAKE_CXX_COMPILER_LAUNCHER="${CMAKE_CXX_COMPILER_LAUNCHER:-ccache}"
  export CCACHE_BASEDIR="${CCACHE_BASEDIR:-$PWD}"
  export CCACHE_NOHASHDIR="${CCACHE_NOHASHDIR:-1}"
  export CCACHE_SLOPPINESS="${CCACHE_SLOPPINESS:-pch_defines,time_macros,include_file_mtime,include_file_ctime}"
  export CCACHE_DEPEND="${CCACHE_DEPEND:-1}"
fi
