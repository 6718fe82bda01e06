#!/usr/bin/env bash
# Installs what is missing, builds (Release) and runs the main job: a short RKHS-PPO step-size
# sweep on CartPole (Box2D; Delta_k = k^-p, p in {0.2, 0.5, 1.5}, 3 seeds), which writes
# results/cartpole_quick/<run>/{config.toml,metrics.csv,summary.json} and the PNG plots.
# Runs already complete with the same resolved config are skipped; a folder written by another
# config is refused (delete results/cartpole_quick, or pass --rerun-changed, to redo them).
set -euo pipefail
cd "$(dirname "$0")/.."
# Idle OpenMP threads sleep instead of spinning: on a shared or oversubscribed machine spinning
# threads made runs 2-5x slower (measured while developing).
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-passive}"
./scripts/setup.sh
source scripts/build-env.sh   # Ninja and ccache when installed
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target rkhs
./build/rkhs sweep experiments/configs/cartpole_quick.toml --results results
./build/rkhs plot results/cartpole_quick
echo "main job done: CSVs and summaries in results/cartpole_quick/, plots in results/cartpole_quick/plots/"
