#!/usr/bin/env bash
# An `rkhs sweep` as a Slurm array job: array task i runs shard i of N, the runs j with
# j mod N == i (`rkhs sweep --shard i/N`), one run at a time with SLURM_CPUS_PER_TASK OpenMP
# threads. Every task writes into the same results folder; a run folder appears only when the
# run is complete, so resubmitting the same command runs only what is missing.
#
#   sbatch --array=0-7 --cpus-per-task=2 scripts/slurm/sweep.sbatch CONFIG [SWEEP OPTIONS...]
#
# CONFIG: the experiment config (or $RKHS_CONFIG when no argument is given); a relative path is
# relative to the folder sbatch was run from (the job's working directory). SWEEP OPTIONS go to
# `rkhs sweep` unchanged (`--set training.max_iterations=4`, `--rerun-changed`); without a terminal
# the sweep prints one line per finished run into the task's log. Environment
# (sbatch passes the submitting shell's environment to the job):
#   RKHS_BIN      the rkhs program (default: `rkhs` on PATH, else $SLURM_SUBMIT_DIR/build/rkhs)
#   RKHS_RESULTS  the --results folder (default: results, relative to the working directory)
#   RKHS_SHARDS   N, the number of shards (default: the array size); needed only when the array
#                 is not 0-(N-1), e.g. resubmitting some tasks: RKHS_SHARDS=8 sbatch --array=3,5 ...
# --threads is SLURM_CPUS_PER_TASK (1 when --cpus-per-task is not given).
#SBATCH --job-name=rkhs-sweep
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail

fail() { echo "sweep.sbatch: error: $*" >&2; exit 2; }

if [[ $# -ge 1 ]]; then
  config=$1
  shift
else
  config=${RKHS_CONFIG:-}
fi
[[ -n "$config" ]] ||
  fail "no config: sbatch --array=0-(N-1) sweep.sbatch CONFIG [SWEEP OPTIONS...]"

[[ -n "${SLURM_ARRAY_TASK_ID:-}" ]] || fail "not an array task (submit with sbatch --array=0-(N-1))"
task=$SLURM_ARRAY_TASK_ID
if [[ -n "${RKHS_SHARDS:-}" ]]; then
  shards=$RKHS_SHARDS
else
  # The array size, which is N only for --array=0-(N-1): a sparse array (--array=3,5, a step)
  # would map tasks to other shards silently.
  count=${SLURM_ARRAY_TASK_COUNT:-}
  max=${SLURM_ARRAY_TASK_MAX:-}
  [[ "$count" =~ ^[0-9]+$ && "$max" =~ ^[0-9]+$ ]] ||
    fail "Slurm did not set SLURM_ARRAY_TASK_COUNT/MAX"
  [[ "${SLURM_ARRAY_TASK_MIN:-}" == 0 && $((max + 1)) == "$count" ]] ||
    fail "the array is not 0-$((count - 1)) (it holds $count tasks, up to $max): set RKHS_SHARDS=N"
  shards=$count
fi
[[ "$task" =~ ^[0-9]+$ && "$shards" =~ ^[0-9]+$ ]] ||
  fail "bad task id or shard count: '$task' '$shards'"
((task < shards)) || fail "array task $task is not below the shard count $shards"

threads=${SLURM_CPUS_PER_TASK:-1}
results=${RKHS_RESULTS:-results}

bin=${RKHS_BIN:-}
if [[ -z "$bin" ]]; then
  if command -v rkhs >/dev/null 2>&1; then
    bin=rkhs
  elif [[ -x "${SLURM_SUBMIT_DIR:-.}/build/rkhs" ]]; then
    bin=${SLURM_SUBMIT_DIR:-.}/build/rkhs
  else
    fail "no rkhs program: set RKHS_BIN (no rkhs on PATH, no ${SLURM_SUBMIT_DIR:-.}/build/rkhs)"
  fi
fi

echo "sweep.sbatch: job ${SLURM_ARRAY_JOB_ID:-?}_$task on $(hostname -s): shard $task/$shards" \
  "of $config, $threads thread(s), results in $results"
# Idle OpenMP threads sleep instead of spinning (a node's cores may be shared).
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
exec "$bin" sweep "$config" --results "$results" --shard "$task/$shards" --jobs 1 \
  --threads "$threads" "$@"
