#!/usr/bin/env python3
"""The Python bindings' overheads, measured side by side in one process:

1. Env.step from Python against the same steps in a C++ loop (rkhs._rkhs._time_cxx_steps): the
   overhead per call, for CartPole (analytic and Box2D) and Acrobot.
2. VectorEnv.step over 1,000 CartPoles, and over 16,384 (where it starts using threads) with 1
   and 2 threads: environment steps per second.
3. rkhs.fit_q from NumPy arrays against `rkhs fit-q` on the same data (a CSV written once):
   the solver's own seconds (SolveReport.seconds) and the end-to-end wall time of each.

    PYTHONPATH=build/python /usr/bin/python3 bench/python_overhead.py --rkhs build/rkhs
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import numpy as np

import rkhs


def python_steps(env, steps):
    env.reset(seed=0)
    n = int(env.action_space.n)
    step, reset = env.step, env.reset
    t0 = time.perf_counter()
    for i in range(steps):
        _, _, te, tr, _ = step(i % n)
        if te or tr:
            reset()
    return time.perf_counter() - t0


def bench_step(name, backend, steps, repeats):
    env = rkhs.make(name, backend=backend)
    py = min(python_steps(env, steps) for _ in range(repeats))
    cxx = min(rkhs._rkhs._time_cxx_steps(env, steps) for _ in range(repeats))
    return {"env": name, "backend": backend, "steps": steps,
            "python_us_per_step": 1e6 * py / steps, "cxx_us_per_step": 1e6 * cxx / steps,
            "overhead_us": 1e6 * (py - cxx) / steps}


def bench_vector(num_envs, steps, threads, repeats):
    rkhs.set_num_threads(threads)
    venv = rkhs.make_vec("cartpole", num_envs)
    venv.reset(seed=0)
    g = np.random.default_rng(0)
    actions = [g.integers(0, 2, size=num_envs) for _ in range(16)]
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(steps):
            venv.step(actions[i % 16])
        best = min(best, time.perf_counter() - t0)
    return {"num_envs": num_envs, "calls": steps, "threads": threads,
            "env_steps_per_second": num_envs * steps / best}


def bench_fit_q(rkhs_bin, n, repeats, threads):
    tmp = tempfile.mkdtemp()
    csv = os.path.join(tmp, "d.csv")
    subprocess.run([rkhs_bin, "demo-eval", "--n", str(n), "--write-data", csv], check=True,
                   capture_output=True)
    flags = ["--standardize", "--lambda", "1e-3", "--gamma", "0.99", "--solver", "lu",
             "--threads", str(threads)]
    prog_fit, prog_wall = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = subprocess.run([rkhs_bin, "fit-q", "--data", csv, *flags], check=True,
                             capture_output=True, text=True).stdout
        prog_wall.append(time.perf_counter() - t0)
        prog_fit.append(json.loads(out)["seconds"])
    data = rkhs.read_transitions_csv(csv)
    # the same data as NumPy arrays (C order, as a NumPy user has them), then into rkhs
    arrays = [np.ascontiguousarray(getattr(data, k)) for k in
              ("states", "actions", "rewards", "next_states", "done")]
    probs = None if data.next_action_probs is None else np.ascontiguousarray(data.next_action_probs)
    nxt = None if data.next_actions is None else np.ascontiguousarray(data.next_actions)
    rkhs.set_num_threads(threads)
    py_fit, py_wall = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        t = rkhs.Transitions(*arrays, next_actions=nxt, next_action_probs=probs)
        krr = rkhs.fit_q(t, standardize=True, lambda_=1e-3, gamma=0.99, solver="lu")
        py_wall.append(time.perf_counter() - t0)
        py_fit.append(krr.report.seconds)
    return {"n": n, "threads": threads, "program_fit_s": statistics.median(prog_fit),
            "program_wall_s": statistics.median(prog_wall), "python_fit_s": statistics.median(py_fit),
            "python_wall_s": statistics.median(py_wall)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rkhs", default="build/rkhs")
    ap.add_argument("--steps", type=int, default=200000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--json", default="")
    args = ap.parse_args()
    out = {"load_average_start": os.getloadavg()}
    out["step"] = [bench_step(*e, args.steps, args.repeats) for e in
                   (("cartpole", "analytic"), ("cartpole", "box2d"), ("acrobot", "analytic"))]
    for r in out["step"]:
        print(f"step {r['env']}/{r['backend']}: Python {r['python_us_per_step']:.3f} us, "
              f"C++ {r['cxx_us_per_step']:.3f} us, overhead {r['overhead_us']:.3f} us per call")
    out["vector"] = [bench_vector(1000, 500, 1, args.repeats)] + [
        bench_vector(16384, 40, t, args.repeats) for t in (1, 2)]
    for r in out["vector"]:
        print(f"VectorEnv.step, {r['num_envs']} CartPoles, {r['threads']} thread(s): "
              f"{r['env_steps_per_second'] / 1e6:.2f}e6 env steps/s")
    out["fit_q"] = bench_fit_q(args.rkhs, args.n, args.repeats, 2)
    f = out["fit_q"]
    print(f"fit_q n = {f['n']}: Fit {f['python_fit_s']:.3f} s from Python vs {f['program_fit_s']:.3f} s "
          f"in `rkhs fit-q` ({100 * (f['python_fit_s'] / f['program_fit_s'] - 1):+.1f}%); end to end "
          f"{f['python_wall_s']:.3f} s vs {f['program_wall_s']:.3f} s (the program also reads the CSV)")
    out["load_average_end"] = os.getloadavg()
    print(f"load average at start {out['load_average_start'][0]:.2f}, end {out['load_average_end'][0]:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
