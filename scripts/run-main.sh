#!/usr/bin/env bash
# Installs what is missing, builds (Release) and runs the main job.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target rkhs
./build/rkhs demo-eval
