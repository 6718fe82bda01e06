#!/usr/bin/env bash
# Installs what is missing, builds (Release) and runs the test suite with CTest.
# The slow statistical tests (label "slow") are excluded; run them with
#   ctest --test-dir build -L slow
set -euo pipefail
cd "$(dirname "$0")/.."
# Idle OpenMP threads sleep instead of spinning: on a shared or oversubscribed machine spinning
# threads made runs 2-5x slower (measured while developing).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
# The test suite also runs a sweep on a real single-node Slurm (tests/slurm, label slurm), so
# Debian's slurm-wlm and munge are installed here (RKHS_SETUP_SLURM=0 leaves them out: the test
# then skips).
RKHS_SETUP_SLURM="${RKHS_SETUP_SLURM:-1}" ./scripts/setup.sh
source scripts/build-env.sh   # Ninja and ccache when installed
# The benchmarks are not part of the test build (-DRKHS_BUILD_BENCH=ON builds them: bench/).
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DRKHS_BUILD_BENCH=OFF
cmake --build build -j"$(nproc)"
# One CTest slot more than cores: several tests mostly wait (mpirun's start and teardown, the
# Slurm daemons, pip, Python's start), so a slot beside them keeps the cores busy (2 cores: 112 s
# of tests with -j2, 107-109 s with -j3, docs/developer_guide.md "Build time").
ctest --test-dir build -LE slow --output-on-failure -j"$(( $(nproc) + 1 ))"
