#!/usr/bin/env python3
"""`mpirun -np R rkhs run` of a landmark RKHS-PPO config against `rkhs run` (docs/design.md §9).

Usage: mpi_run_ppo_test.py RKHS_BINARY CASE, CASE one of
  equal   R = 2 and 3 on a short CartPole config with training.collectors = 6 (checkpoints every
          2 iterations, which gather every rank's part on rank 0): metrics.csv equals the
          one-process file in every column but the timings, bit for bit (the ranks sum each
          fit's normal equations per collector in collector order, as one process does: the
          tolerance is zero), summary.json's figures and policy.bin's bytes likewise; only
          rank 0 writes (one run folder, no stray files); then a warm start from that run's
          policy.bin (policy.initial) on 2 ranks equals it on one process, bit for bit;
  errors  `rkhs sweep` under mpirun, too few collectors, another representation, another kind:
          one `rkhs: error:` line each, a non-zero exit, nothing under --results (no run folder,
          no temporary); no hang (every run under a timeout, and CTest's TIMEOUT of this case is
          30 s, 120 s sanitized).
Exits 77 (CTest's SKIP_RETURN_CODE) with a message when mpirun is not installed.
"""
import csv
import json
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import mpi_testing  # noqa: E402  (the mpirun command line and the timed run)
from mpi_testing import mpirun_prefix  # noqa: E402

TIMEOUT = 300  # seconds per run: a hang fails the test instead of stalling CTest

CONFIG = """
[experiment]
name = "mpi_ppo"
seed = 3

[env]
name = "cartpole"

[schedule]
rule = "kl-target"
kl_target = 0.05
kl_power = 1.0

[samples]
initial = 400
replay_batches = 0
replay_max_transitions = 1000

[kernel]
type = "gaussian"
bandwidth = 1.0

[training]
max_iterations = 5
standardize = "first-batch"
behavior_epsilon = 0.1
collectors = 6
checkpoint_every = 2
mirror_steps = 2
q_baseline = "state-value"

[policy]
representation = "landmark"

[landmarks]
ald_threshold = 0.05
max_size = 150
when_full = "replace"

[eval]
every = 2
episodes = 10
"""


def run(cmd):
    return mpi_testing.run(cmd, TIMEOUT)


def run_folder(results):
    exp = os.path.join(results, "mpi_ppo")
    entries = sorted(os.listdir(exp))
    runs = [e for e in entries if not e.startswith(".")]
    if len(runs) != 1 or any(e.startswith(".tmp") for e in entries):
        sys.exit(f"FAIL: {exp} holds {entries} (expected one run folder)")
    return os.path.join(exp, runs[0])


def metrics(folder):
    with open(os.path.join(folder, "metrics.csv")) as f:
        rows = list(csv.reader(f))
    header = rows[0]
    keep = [i for i, name in enumerate(header) if not name.endswith("seconds")]
    return [header[i] for i in keep], [[r[i] for i in keep] for r in rows[1:]]


TIMING_KEYS = {"wall_seconds", "finished_at", "eval_seconds", "wall_seconds_to_solved",
               "wall_seconds_to_threshold", "steps_per_second"}


def summary(folder):
    with open(os.path.join(folder, "summary.json")) as f:
        s = json.load(f)
    return {k: v for k, v in s.items() if k not in TIMING_KEYS and "seconds" not in k}


def check_equal(rkhs, tmp):
    cfg = os.path.join(tmp, "ppo.toml")
    with open(cfg, "w") as f:
        f.write(CONFIG)
    one = os.path.join(tmp, "one")
    p = run([rkhs, "run", cfg, "--results", one, "--no-progress", "--threads", "1"])
    if p.returncode != 0:
        sys.exit(f"FAIL: rkhs run: {p.returncode}\n{p.stderr}")
    ref = run_folder(one)
    ref_header, ref_rows = metrics(ref)
    if len(ref_rows) != 5:
        sys.exit(f"FAIL: {len(ref_rows)} metrics rows (expected 5)")
    with open(os.path.join(ref, "policy.bin"), "rb") as f:
        ref_policy = f.read()
    for ranks in (2, 3):
        out = os.path.join(tmp, f"r{ranks}")
        p = run(mpirun_prefix(ranks) + [rkhs, "run", cfg, "--results", out, "--no-progress",
                                        "--threads", "1"])
        if p.returncode != 0:
            sys.exit(f"FAIL: mpirun -np {ranks} rkhs run: {p.returncode}\n{p.stdout}\n{p.stderr}")
        if p.stdout.count("completed,") != 1:
            sys.exit(f"FAIL: {ranks} ranks: expected one summary (rank 0's):\n{p.stdout}")
        got = run_folder(out)
        header, rows = metrics(got)
        if header != ref_header:
            sys.exit(f"FAIL: {ranks} ranks: metrics.csv columns {header} != {ref_header}")
        for k, (a, b) in enumerate(zip(rows, ref_rows)):
            diff = [h for h, x, y in zip(header, a, b) if x != y]
            if diff:
                sys.exit(f"FAIL: {ranks} ranks: iteration {k + 1} differs in {diff}")
        if len(rows) != len(ref_rows):
            sys.exit(f"FAIL: {ranks} ranks: {len(rows)} rows, one process {len(ref_rows)}")
        s, r = summary(got), summary(ref)
        diff = sorted(k for k in set(s) | set(r) if s.get(k) != r.get(k))
        if diff:
            sys.exit(f"FAIL: {ranks} ranks: summary.json differs in {diff}")
        with open(os.path.join(got, "policy.bin"), "rb") as f:
            if f.read() != ref_policy:
                sys.exit(f"FAIL: {ranks} ranks: policy.bin differs")
        print(f"{ranks} ranks: metrics.csv ({len(rows)} rows), summary.json and policy.bin equal "
              "the one-process run's")
    check_warm_start(rkhs, tmp, os.path.join(ref, "policy.bin"))


def check_warm_start(rkhs, tmp, initial):
    """policy.initial under mpirun: every rank reads the file and rebuilds the landmark learner's
    state from it; metrics.csv and policy.bin equal the one-process warm start's bit for bit."""
    text = CONFIG.replace('representation = "landmark"\n',
                          f'representation = "landmark"\ninitial = "{initial}"\n')
    text = text.replace("max_iterations = 5", "max_iterations = 2")
    cfg = os.path.join(tmp, "warm.toml")
    with open(cfg, "w") as f:
        f.write(text)
    folders = []
    for ranks in (1, 2):
        out = os.path.join(tmp, f"warm{ranks}")
        prefix = mpirun_prefix(ranks) if ranks > 1 else []
        p = run(prefix + [rkhs, "run", cfg, "--results", out, "--no-progress", "--threads", "1"])
        if p.returncode != 0:
            sys.exit(f"FAIL: warm start on {ranks} rank(s): {p.returncode}\n{p.stdout}\n{p.stderr}")
        folders.append(run_folder(out))
    (h1, r1), (h2, r2) = metrics(folders[0]), metrics(folders[1])
    if h1 != h2 or r1 != r2 or len(r1) != 2:
        sys.exit(f"FAIL: the warm start's metrics.csv differs on 2 ranks ({len(r1)} rows)")
    with open(os.path.join(folders[0], "policy.bin"), "rb") as a, \
            open(os.path.join(folders[1], "policy.bin"), "rb") as b:
        if a.read() != b.read():
            sys.exit("FAIL: the warm start's policy.bin differs on 2 ranks")
    print("warm start (policy.initial): 2 ranks equal one process (metrics.csv, policy.bin)")


def entries_under(folder):
    """Every file and folder under `folder` (none when it does not exist)."""
    return sorted(os.path.relpath(os.path.join(root, name), folder)
                  for root, dirs, files in os.walk(folder) for name in dirs + files)


def expect_error(cmd, fragment, results):
    """`cmd` (which writes under `results`) fails with one error line holding `fragment` and
    publishes nothing: `results` stays absent or empty (no run folder, no temporary)."""
    p = run(cmd + ["--results", results, "--no-progress"])
    lines = [l for l in p.stderr.splitlines() if l.startswith("rkhs: error:")]
    if p.returncode == 0 or len(lines) != 1 or fragment not in lines[0]:
        sys.exit(f"FAIL: {' '.join(cmd)}: exit {p.returncode}, expected one error line with "
                 f"{fragment!r}:\n{p.stderr}")
    left = entries_under(results)
    if left:
        sys.exit(f"FAIL: {' '.join(cmd)}: the refused run left {left} under --results")
    print(f"refused: {lines[0]}")


def check_errors(rkhs, tmp):
    cfg = os.path.join(tmp, "ppo.toml")
    with open(cfg, "w") as f:
        f.write(CONFIG)
    res = os.path.join(tmp, "res")
    expect_error(mpirun_prefix(2) + [rkhs, "sweep", cfg], "rkhs sweep: under mpirun (2 ranks)", res)
    expect_error(mpirun_prefix(3) + [rkhs, "run", cfg, "--set", "training.collectors=2"],
                 "config key 'training.collectors' = 2: under mpirun (3 ranks)", res)
    expect_error(mpirun_prefix(2) + [rkhs, "run", cfg, "--set", 'policy.representation="exact"',
                                     "--set", "training.mirror_steps=1", "--set",
                                     "training.behavior_epsilon=0.0", "--set",
                                     'training.q_baseline="none"'],
                 "config key 'policy.representation' = \"exact\"", res)
    other = os.path.join(tmp, "trpo.toml")
    with open(other, "w") as f:
        f.write('[experiment]\nkind = "trpo"\nname = "t"\n[env]\nname = "cartpole"\n')
    expect_error(mpirun_prefix(2) + [rkhs, "run", other], "experiment kind 'trpo'", res)


def main():
    if len(sys.argv) != 3 or sys.argv[2] not in ("equal", "errors"):
        sys.exit(__doc__)
    if shutil.which("mpirun") is None:
        print("SKIP: mpirun not found (apt-get install openmpi-bin libopenmpi-dev)")
        sys.exit(77)
    rkhs = os.path.abspath(sys.argv[1])
    with tempfile.TemporaryDirectory() as tmp:
        (check_equal if sys.argv[2] == "equal" else check_errors)(rkhs, tmp)
    print("PASS")


if __name__ == "__main__":
    main()
