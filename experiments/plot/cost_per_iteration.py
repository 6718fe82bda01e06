#!/usr/bin/python3
"""RKHS-PPO's cost per iteration against the iteration k, one curve per policy representation.

  cost_per_iteration.py --out FIG.png [--table TABLE.md] "LABEL=RESULTS/EXPERIMENT" ...

Each argument is one curve: the complete runs of an experiment folder (their mean over seeds when
there are several). The top panel is metrics.csv's train_seconds (rollout, fits and steps of the
iteration; evaluation excluded) on a log scale, the bottom one the policy's stored centres
(num_centers: every fitted pair for exact, A m for the dictionary, the atoms for the landmark
span). The table gives, per curve, the training wall of iterations 10, 100 and the last one, their
ratio to iteration 10, and the total training seconds.
"""
import argparse
import os
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import print_table  # noqa: E402
from plot_results import read_labeled_runs  # noqa: E402  (the one run reader)


def mean_curve(runs, key):
    """Iterations 1..K present in every run, and the mean of `key` over the runs."""
    length = min(len(c[key]) for _, c in runs)
    if length == 0:
        return np.arange(0), np.zeros(0)
    y = np.mean([np.asarray(c[key][:length], dtype=float) for _, c in runs], axis=0)
    return np.arange(1, length + 1), y


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="the PNG to write")
    ap.add_argument("--table", help="also write the table (Markdown) here")
    ap.add_argument("--title", default="RKHS-PPO: training wall per iteration")
    ap.add_argument("curves", nargs="+", help="LABEL=EXPERIMENT_DIR")
    args = ap.parse_args()
    curves = []
    for text in args.curves:
        label, runs = read_labeled_runs(text, "cost_per_iteration", ("train_seconds",))
        k, wall = mean_curve(runs, "train_seconds")
        _, centres = mean_curve(runs, "num_centers")
        curves.append((label, k, wall, centres, len(runs)))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
    for label, k, wall, centres, n in curves:
        name = f"{label} ({n} run{'s' if n > 1 else ''})"
        top.plot(k, wall, label=name, lw=1.2)
        bottom.plot(k, centres, label=name, lw=1.2)
    top.set_yscale("log")
    top.set_ylabel("train_seconds per iteration [s]")
    top.set_title(args.title)
    top.grid(True, which="both", alpha=0.3)
    top.legend()
    bottom.set_yscale("log")
    bottom.set_ylabel("stored centres (num_centers)")
    bottom.set_xlabel("iteration k")
    bottom.grid(True, which="both", alpha=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")

    rows = ["| representation | runs | iterations | wall of k = 10 [s] | k = 100 [s] | last k [s] "
            "| last / k = 10 | total train [s] | centres at the end |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]

    def at(wall, i):
        return wall[i - 1] if len(wall) >= i else float("nan")

    for label, k, wall, centres, n in curves:
        # A single iteration's wall is noisy: the figure at k is the median of k-2 .. k+2.
        def smooth(i):
            lo, hi = max(0, i - 3), min(len(wall), i + 2)
            return float(np.median(wall[lo:hi])) if hi > lo else float("nan")
        w10, w100, wlast = smooth(10), smooth(100), smooth(len(wall))
        rows.append(f"| {label} | {n} | {len(wall)} | {w10:.4f} | {w100:.4f} | {wlast:.4f} | "
                    f"{wlast / w10:.2f} | {float(np.sum(wall)):.1f} | {int(centres[-1])} |")
    print_table(rows, args.table)


if __name__ == "__main__":
    main()
