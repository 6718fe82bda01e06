#!/usr/bin/env bash
# The sanitizer job: builds the library, the program and the tests with AddressSanitizer and
# UndefinedBehaviorSanitizer (-DRKHS_SANITIZE="address;undefined", -O1 -g, no benchmarks) in
# build-sanitize/ and runs the default suite (ctest -LE slow; the fuzz corpus included). Any
# sanitizer report fails the test that triggered it (halt_on_error, leaks checked).
#   ./scripts/run-sanitized-tests.sh            # about 35 min on 2 cores from a fresh build
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:halt_on_error=1:abort_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
./scripts/setup.sh
cmake -S . -B build-sanitize -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DRKHS_SANITIZE="address;undefined" -DRKHS_BUILD_BENCH=OFF
cmake --build build-sanitize -j"$(nproc)"
# The C++ tests as they are; then the Python tests, whose interpreter is not sanitized: the ASan
# and UBSan runtimes must come first in its library list (LD_PRELOAD, else ASan aborts with
# "ASan runtime does not come first in initial library list"), and Python's own allocations
# are not leak-checked (detect_leaks=0).
ctest --test-dir build-sanitize -LE slow -E '^python_|^mpi_' --output-on-failure -j"$(nproc)" --timeout 1200
# The mpirun tests with ASan and UBSan but without the leak check: OpenMPI's own allocations
# (ompi_op_base_op_select and its unloaded plugins, which LSan cannot name) are never freed; the
# code they run, base::Comm and the distributed fit, is leak-checked above through the in-process
# ranks of eval_tests and base_tests.
ASAN_OPTIONS="detect_leaks=0:halt_on_error=1:abort_on_error=1" \
  ctest --test-dir build-sanitize -L mpi --output-on-failure --timeout 1200
preload="$(${CXX:-g++} -print-file-name=libasan.so) $(${CXX:-g++} -print-file-name=libubsan.so)"
LD_PRELOAD="$preload" ASAN_OPTIONS="detect_leaks=0:halt_on_error=1:abort_on_error=1" \
  ctest --test-dir build-sanitize -LE slow -R '^python_' --output-on-failure -j"$(nproc)" --timeout 1200
