#!/usr/bin/python3
"""The distributed Nystrom fit (`mpirun -np R rkhs fit-q --solver nystrom`) at scale: wall time,
peak RSS per rank, the read, the m x m Allreduce's share, and strong scaling 1 -> 2 ranks.

  /usr/bin/python3 bench/mpi_scaling.py --build build --data-dir /tmp/rkhs_mpi_bench \
      [--sizes 1000000 10000000] [--landmarks 1000] [--ranks 1 2] [--json out.json]

Data: CartPole-like i.i.d. transitions (d = 4, 2 actions, the expected next-action form; the
recipe of bench/compare_python.py's cartpole_like), written once per size to
DATA_DIR/cartpole_like_N.csv in chunks of 10^6 rows (9 significant digits; reused when present).
Every run: `mpirun --allow-run-as-root --oversubscribe -np R /usr/bin/time -v rkhs fit-q
--solver nystrom --landmarks M --landmark-selection uniform --standardize --threads 1 ...` (one
OpenMP thread per rank: R ranks on R cores), so each rank's peak RSS is its own /usr/bin/time
line; R = 1 runs under mpirun too (a single-rank world reads the file in one process, as a plain
`rkhs fit-q` does). Each fit-q prints its summary: seconds (the Fit), assembly_seconds,
read_seconds (the slowest rank's CSV read), allreduce_seconds (the sum of the m x m system, as
the last rank to reach it measured it) and allreduce_wait_seconds (the imbalance). The coefficients
of every R are compared with R = 1's (max |beta_R - beta_1| / max |beta_1|) when --compare is given
(it writes --output, whose JSON holds q_hat: n doubles).
Strong-scaling efficiency = T_1 / (R T_R) of the whole process's wall time and of the Fit alone.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cartpole_like import cartpole_like  # noqa: E402  (the one CartPole-like recipe)

HEADER = "s0,s1,s2,s3,a,r,ns0,ns1,ns2,ns3,done,pi0,pi1"


def write_data(path, n, seed=0, chunk=1_000_000):
    if os.path.exists(path):
        return
    tmp = path + ".part"
    fmt = ["%.9g"] * 4 + ["%d", "%.9g"] + ["%.9g"] * 4 + ["%d", "%.9g", "%.9g"]
    t0 = time.perf_counter()
    with open(tmp, "w") as f:
        f.write(HEADER + "\n")
        for c, start in enumerate(range(0, n, chunk)):
            rows = min(chunk, n - start)
            s, a, r, ns, done, _na, pi = cartpole_like(rows, seed + c)
            np.savetxt(f, np.column_stack([s, a, r, ns, done, pi]), delimiter=",", fmt=fmt)
    os.replace(tmp, path)
    print(f"wrote {path}: {n} rows, {os.path.getsize(path) / 2**30:.2f} GiB, "
          f"{time.perf_counter() - t0:.0f} s", flush=True)


def fit(build, data, ranks, landmarks, output=None):
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(ranks),
           "/usr/bin/time", "-v", os.path.join(build, "rkhs"), "fit-q", "--data", data,
           "--solver", "nystrom", "--landmarks", str(landmarks), "--landmark-selection",
           "uniform", "--standardize", "--kernel", "gaussian", "--bandwidth", "1", "--lambda",
           "1e-6", "--gamma", "0.99", "--threads", "1"]
    if output:
        cmd += ["--output", output]
    env = dict(os.environ, OMP_NUM_THREADS="1", OMP_WAIT_POLICY="passive")
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit(f"FAIL: {' '.join(cmd)}\n{p.stdout}\n{p.stderr}")
    summary = json.loads([l for l in p.stdout.splitlines() if l.startswith("{")][0])
    rss = [int(x) / 2**20 for x in re.findall(r"Maximum resident set size \(kbytes\): (\d+)",
                                                 p.stderr)]
    return {"ranks": ranks, "wall_seconds": wall, "peak_rss_gib_per_rank": rss,
            "fit_seconds": summary["seconds"], "assembly_seconds": summary["assembly_seconds"],
            "read_seconds": summary["read_seconds"],
            "allreduce_seconds": summary["allreduce_seconds"],
            "allreduce_wait_seconds": summary["allreduce_wait_seconds"],
            "converged": summary["converged"], "message": summary["message"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--data-dir", required=True)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--landmarks", type=int, default=1000)
    ap.add_argument("--skip-one-rank-above", type=int, default=1_000_000,
                    help="sizes above this run only with the largest rank count")
    ap.add_argument("--compare", action="store_true",
                    help="write each fit's --output and compare beta with one rank's")
    ap.add_argument("--json")
    args = ap.parse_args()
    os.makedirs(args.data_dir, exist_ok=True)
    print(f"load average before: {os.getloadavg()}", flush=True)
    rows = []
    for n in args.sizes:
        data = os.path.join(args.data_dir, f"cartpole_like_{n}.csv")
        write_data(data, n)
        ranks = args.ranks if n <= args.skip_one_rank_above else [max(args.ranks)]
        base = None
        for r in ranks:
            out = os.path.join(args.data_dir, f"q_{n}_{r}.json") if args.compare else None
            row = fit(args.build, data, r, args.landmarks, out)
            row["n"] = n
            row["load_average_after"] = os.getloadavg()[0]
            if out:
                beta = np.array(json.load(open(out))["beta"])
                if base is None:
                    base = beta
                row["beta_relative_difference_to_first"] = float(
                    np.max(np.abs(beta - base)) / np.max(np.abs(base)))
                os.remove(out) if r != ranks[0] else None
            rows.append(row)
            print(json.dumps(row), flush=True)
        one = next((x for x in rows if x["n"] == n and x["ranks"] == 1), None)
        for x in rows:
            if one and x["n"] == n and x["ranks"] > 1:
                x["efficiency_wall"] = one["wall_seconds"] / (x["ranks"] * x["wall_seconds"])
                x["efficiency_fit"] = one["fit_seconds"] / (x["ranks"] * x["fit_seconds"])
                print(f"n = {n}, {x['ranks']} ranks: efficiency {x['efficiency_wall']:.3f} (wall), "
                      f"{x['efficiency_fit']:.3f} (fit)", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
