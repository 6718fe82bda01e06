#!/usr/bin/env bash
# The sanitizer job: builds the library, the program and the tests with AddressSanitizer and
# UndefinedBehaviorSanitizer (-DRKHS_SANITIZE="address;undefined", -O1 -g, no benchmarks) in
# build-sanitize/ and runs the default suite (ctest -LE slow; the fuzz corpus included). Any
# sanitizer report fails the test that triggered it (halt_on_error, leaks checked).
#   ./scripts/run-sanitized-tests.sh            # about 25 min on 2 cores
set -euo pipefail
cd "$(dirname "$0")/.."
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:halt_on_error=1:abort_on_error=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
./scripts/setup.sh
cmake -S . -B build-sanitize -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DRKHS_SANITIZE="address;undefined" -DRKHS_BUILD_BENCH=OFF
cmake --build build-sanitize -j"$(nproc)"
ctest --test-dir build-sanitize -LE slow --output-on-failure -j"$(nproc)" --timeout 1200
