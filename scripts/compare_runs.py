#!/usr/bin/env python3
"""Checks that a change leaves results bit-identical: runs one config of every experiment kind
(shortened with --set; the main job as its whole sweep) with two `rkhs` binaries and compares,
run by run, metrics.csv (timing columns, *seconds*, dropped), summary.json (timing keys dropped;
keys one side adds are listed) and the resolved config.toml. irl-continuous reads demonstrations
written first by BEFORE's `rkhs irl demos` from a 6-iteration expert.

Usage: scripts/compare_runs.py BEFORE_RKHS AFTER_RKHS OUTDIR [CASE ...]   (from the source root)
Exit status 1 if anything differs."""
import csv, json, os, subprocess, sys, shutil

before, after, out = sys.argv[1:4]
CASES = [
    ("main-job", "experiments/configs/cartpole_quick.toml", ["SWEEP"]),
    ("ppo", "experiments/configs/cartpole_quick.toml", ["seed=1"]),
    ("ppo-bandit", "experiments/configs/bandit_stepsize.toml", ["training.max_iterations=50"]),
    ("ppo-clip", "experiments/configs/baseline_cartpole_ppo_clip.toml", ["ppo_clip.total_timesteps=4096"]),
    ("reps", "experiments/configs/reps_functions.toml", ["search.max_iterations=30"]),
    ("more", "experiments/configs/more_functions.toml", ["search.max_iterations=30"]),
    ("reps-env", "experiments/configs/reps_envs.toml", ["search.max_iterations=3"]),
    ("improvement-bounds", "experiments/configs/improvement_bounds.toml", ["pairs.count=50"]),
    ("implicit-trust-vi", "experiments/configs/implicit_trust_vi.toml", []),
    ("irl-tabular", "experiments/configs/irl_twostate.toml", []),
    ("sample-complexity", "experiments/configs/sample_complexity_gaussian.toml", ["sample.n=256"]),
    ("irl-continuous", "experiments/configs/irl_cartpole.toml", ["training.max_iterations=4", "DEMOS"]),
    ("chain-mirror-descent", "experiments/configs/open_problems_norms_chain.toml", ["training.iterations=3"]),
]
only = sys.argv[4:]
os.makedirs(out, exist_ok=True)
DEMOS = os.path.join(out, "demos.csv")
EXPERT = os.path.join(out, "expert_short.toml")
TIMING_KEYS = {"finished_at", "started_at", "git_commit", "steps_per_second", "hostname", "host",
               "threads", "run_seconds", "train_seconds", "eval_seconds"}

def timing(k):
    return "seconds" in k or k in TIMING_KEYS

def strip(v):
    """A summary value without its timing entries (nested dicts too)."""
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if not timing(k)}
    return v

def run(binary, side, name, cfg, sets):
    res = os.path.join(out, name, side)
    shutil.rmtree(res, ignore_errors=True)
    verb = "sweep" if sets == ["SWEEP"] else "run"
    cmd = [binary, verb, cfg, "--results", res, "--no-progress", "--threads", "1"]
    for s in sets:
        if s == "DEMOS":
            cmd += ["--set", f"demos.path='{DEMOS}'"]
        elif s != "SWEEP":
            cmd += ["--set", s]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        print(f"{name}: {binary} failed: {p.stderr.strip()[-400:]}")
    return res

def runs_of(res):
    found = {}
    for root, _, files in os.walk(res):
        if "summary.json" in files:
            found[os.path.relpath(root, res)] = root
    return found

def read_csv(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    if not rows:
        return [], []
    keep = [i for i, h in enumerate(rows[0]) if not timing(h)]
    return [rows[0][i] for i in keep], [[r[i] for i in keep] for r in rows[1:]]

if not only or "irl-continuous" in only:
    with open("experiments/configs/irl_cartpole_expert.toml") as f:
        text = "\n".join("max_iterations = 6" if line.startswith("max_iterations") else line
                         for line in f.read().splitlines())
    with open(EXPERT, "w") as f:
        f.write(text + "\n")
    subprocess.run([before, "irl", "demos", "--config", EXPERT, "--episodes", "5", "--output", DEMOS],
                   check=True, capture_output=True)

bad = 0
for name, cfg, sets in CASES:
    if only and name not in only:
        continue
    a = runs_of(run(before, "before", name, cfg, sets))
    b = runs_of(run(after, "after", name, cfg, sets))
    if set(a) != set(b) or not a:
        print(f"{name}: run folders differ: {sorted(a)} vs {sorted(b)}"); bad += 1; continue
    for rid in sorted(a):
        ha, ra = read_csv(os.path.join(a[rid], "metrics.csv"))
        hb, rb = read_csv(os.path.join(b[rid], "metrics.csv"))
        if ha != hb:
            print(f"{name}/{rid}: header differs:\n  {ha}\n  {hb}"); bad += 1
        elif ra != rb:
            diff = sum(1 for x, y in zip(ra, rb) for u, v in zip(x, y) if u != v)
            print(f"{name}/{rid}: {diff} cells differ (rows {len(ra)} vs {len(rb)})"); bad += 1
            for x, y in zip(ra, rb):
                if x != y:
                    print("   ", [(h, u, v) for h, u, v in zip(ha, x, y) if u != v][:4]); break
        sa = json.load(open(os.path.join(a[rid], "summary.json")))
        sb = json.load(open(os.path.join(b[rid], "summary.json")))
        common = [k for k in sa if k in sb and not timing(k)]
        diffs = [k for k in common if strip(sa[k]) != strip(sb[k])]
        added = sorted(k for k in sb if k not in sa)
        removed = sorted(k for k in sa if k not in sb)
        ca = open(os.path.join(a[rid], "config.toml")).read()
        cb = open(os.path.join(b[rid], "config.toml")).read()
        status = "identical" if not diffs else "DIFFERENT " + str([(k, sa[k], sb[k]) for k in diffs])
        if diffs: bad += 1
        print(f"{name}/{rid}: metrics.csv {len(ra)} rows x {len(ha)} non-timing columns identical; "
              f"summary {status}; config.toml {'identical' if ca == cb else 'differs'}; "
              f"added keys {added}; removed {removed}")
print("DIFFERENCES" if bad else "ALL IDENTICAL", bad)
sys.exit(1 if bad else 0)
