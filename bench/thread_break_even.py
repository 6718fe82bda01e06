#!/usr/bin/env python3
"""Where a second thread starts to pay: the Gram matrix (Gaussian, d = 4, X against itself, the
symmetric tiled path) and a fixed-point KRR fit (dense LU) timed with rkhs.set_num_threads(1) and
(2) over problem sizes, median of --repeats, the two counts interleaved so that a change of the
machine's load hits both alike. Prints one line per size and, with --json, writes them.

    PYTHONPATH=build/python /usr/bin/python3 bench/thread_break_even.py --repeats 7
"""
import argparse
import json
import os
import statistics
import time

import numpy as np

import rkhs


def timed(f, repeats, threads):
    """Median seconds of f() for each thread count, the counts alternating call by call."""
    out = {t: [] for t in threads}
    f()  # first touch, caches
    for _ in range(repeats):
        for t in threads:
            rkhs.set_num_threads(t)
            t0 = time.perf_counter()
            f()
            out[t].append(time.perf_counter() - t0)
    return {t: statistics.median(v) for t, v in out.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--gram", type=int, nargs="+", default=[128, 256, 320, 384, 512, 768, 1024, 2048])
    ap.add_argument("--fit", type=int, nargs="+", default=[100, 200, 400, 800, 1600])
    ap.add_argument("--json")
    args = ap.parse_args()
    before = rkhs.get_num_threads()
    rows = []
    g = np.random.default_rng(0)
    kernel = rkhs.Kernel("gaussian", bandwidth=0.7)
    print(f"load average before: {os.getloadavg()}")
    for n in args.gram:
        X = np.asfortranarray(g.normal(size=(n, 4)))
        out = np.empty((n, n), order="F")
        t = timed(lambda: kernel.gram(X, out=out), args.repeats * (4 if n <= 512 else 1), (1, 2))
        rows.append({"what": "gram", "n": n, "t1": t[1], "t2": t[2], "speedup": t[1] / t[2]})
        print(f"gram n={n:5d}: 1 thread {t[1] * 1e3:8.3f} ms, 2 threads {t[2] * 1e3:8.3f} ms, "
              f"speedup {t[1] / t[2]:.2f}", flush=True)
    for n in args.fit:
        s = g.normal(size=(n, 4))
        data = rkhs.Transitions(s, g.integers(0, 2, size=n), np.cos(s[:, 0]),
                                s + 0.05 * g.normal(size=(n, 4)), np.zeros(n),
                                next_actions=g.integers(0, 2, size=n))
        fit = lambda: rkhs.fit_q(data, kernel={"type": "gaussian", "bandwidth": 0.7},
                                 lambda_=1e-3, gamma=0.9, solver="lu")
        t = timed(fit, args.repeats, (1, 2))
        rows.append({"what": "fit_q lu", "n": n, "t1": t[1], "t2": t[2], "speedup": t[1] / t[2]})
        print(f"fit_q lu n={n:5d}: 1 thread {t[1] * 1e3:8.2f} ms, 2 threads {t[2] * 1e3:8.2f} ms, "
              f"speedup {t[1] / t[2]:.2f}", flush=True)
    rkhs.set_num_threads(before)
    print(f"load average after: {os.getloadavg()}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "repeats": args.repeats}, f, indent=1)


if __name__ == "__main__":
    main()
