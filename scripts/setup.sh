#!/usr/bin/env bash
# Installs exactly the Debian packages rkhs-rl needs. Idempotent and non-interactive:
# packages already present are skipped, and `apt-get update` runs at most once.
set -euo pipefail

packages=(
  build-essential cmake pkg-config
  ninja-build ccache       # the build (scripts/build-env.sh): Ninja's scheduling, and the compiler
                           # cache that lets the pip-install test reuse the test build's objects
  libeigen3-dev            # dense/sparse linear algebra
  libsuitesparse-dev       # UMFPACK (sparse LU), CHOLMOD
  libnlopt-cxx-dev         # NLopt C++ API (REPS/MORE duals)
  libbox2d-dev             # Box2D 2.4 physics backend
  libbenchmark-dev         # Google Benchmark
  libgtest-dev libgmock-dev
  libcli11-dev             # command line of `rkhs`
  libtomlplusplus-dev      # TOML configs
  nlohmann-json3-dev       # JSON output
  python3-matplotlib       # plots
  pybind11-dev python3-dev python3-numpy python3-pytest   # the Python module rkhs and its tests
  python3-venv python3-setuptools python3-wheel   # pip install --no-build-isolation . (pyproject.toml)
  libopenmpi-dev openmpi-bin   # fit-q under mpirun (RKHS_WITH_MPI) and its tests
)
if [[ "${RKHS_SETUP_BENCH_EXTRAS:-0}" == 1 ]]; then
  # Only for bench/compare_python.py and the BLAS-backend comparison.
  # libopenblas0-pthread: the fair BLAS peer (Debian's default reference BLAS is ~5x slower);
  # threadpoolctl: compare_python.py prints and checks which BLAS NumPy actually loaded.
  # python3-torch: bench/ppo_clip_torch.py, the PyTorch peer of PPO-clip.
  packages+=(python3-numpy python3-scipy python3-sklearn python3-threadpoolctl
             libopenblas0-pthread libopenblas-pthread-dev python3-torch)
fi
if [[ "${RKHS_SETUP_SLURM:-0}" == 1 ]]; then
  # Only for the Slurm test (tests/slurm, ctest -L slurm), which starts its own daemons.
  # Optional: the packages enable (and under systemd start) munge, slurmctld and slurmd services.
  packages+=(slurm-wlm munge)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [[ ${#missing[@]} -eq 0 ]]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
