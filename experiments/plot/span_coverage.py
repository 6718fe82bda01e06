#!/usr/bin/python3
"""How much of each rollout a landmark-span RKHS-PPO run's dictionary misses, against iteration k.

  span_coverage.py [--out FIG.png] [--table TABLE.md] [--from K] "LABEL=RESULTS/EXPERIMENT[:param=value,...]" ...

Each argument is one curve: the complete runs of an experiment folder (filtered by summary.json
params when given), averaged over the runs. The top panel is metrics.csv's span_miss_fraction
(the fraction of the rollout's pairs whose ALD residual stays above landmarks.ald_threshold
because the dictionary is full), the middle one span_residual_mean (that residual relative to
k(s,s), averaged over the rollout's pairs), the bottom one the 100-episode evaluation return.
The table gives per curve: runs, the iteration at which the dictionary stopped growing (median),
the atoms, the mean miss fraction and mean residual over iterations >= K (default 10), and the
median over runs of the last evaluation.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import finish_axes, print_table, save_figure  # noqa: E402
from plot_results import read_labeled_runs  # noqa: E402  (the one run reader)

COLUMNS = ("span_miss_fraction", "span_residual_mean", "num_centers", "eval_return")


def curve_rows(runs, start):
    """Per run: (iteration the atoms stopped growing, atoms, mean miss, mean residual, last eval)."""
    rows = []
    for _, c in runs:
        it = np.asarray(c["iteration"], dtype=float)
        atoms = np.asarray(c["num_centers"], dtype=float)
        grew = np.nonzero(np.diff(atoms) > 0)[0]
        full_at = int(it[grew[-1] + 1]) if grew.size else int(it[0])
        late = it >= start
        miss = np.asarray(c["span_miss_fraction"], dtype=float)[late]
        res = np.asarray(c["span_residual_mean"], dtype=float)[late]
        ev = np.asarray(c["eval_return"], dtype=float)
        ev = ev[np.isfinite(ev)]
        rows.append((full_at, atoms[-1], np.mean(miss) if miss.size else np.nan,
                     np.mean(res) if res.size else np.nan, ev[-1] if ev.size else np.nan))
    return np.array(rows, dtype=float)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", help="the PNG to write")
    ap.add_argument("--table", help="also write the table (Markdown) here")
    ap.add_argument("--from", dest="start", type=int, default=10,
                    help="average the misses over iterations >= this (default 10)")
    ap.add_argument("--title", default="Landmark span: what the dictionary misses of each rollout")
    ap.add_argument("curves", nargs="+", help="LABEL=EXPERIMENT_DIR[:param=value,...]")
    args = ap.parse_args()
    curves = []
    for text in args.curves:
        curves.append(read_labeled_runs(text, "span_coverage", COLUMNS))

    lines = [f"| run | runs | atoms stop growing at iteration (median) | atoms | miss fraction, "
             f"iterations >= {args.start} | mean residual / k(s,s) | last eval (median) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, runs in curves:
        r = curve_rows(runs, args.start)
        lines.append(f"| {label} | {len(runs)} | {np.median(r[:, 0]):.0f} | {np.median(r[:, 1]):.0f} "
                     f"| {np.mean(r[:, 2]):.3f} (runs {np.min(r[:, 2]):.3f}-{np.max(r[:, 2]):.3f}) "
                     f"| {np.mean(r[:, 3]):.3f} | {np.median(r[:, 4]):.1f} |")
    print_table(lines, args.table)
    if not args.out:
        return

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8.5), sharex=True)
    for i, (label, runs) in enumerate(curves):
        color = f"C{i}"
        length = min(len(c["iteration"]) for _, c in runs)
        k = np.asarray(runs[0][1]["iteration"][:length], dtype=float)
        for ax, key in zip(axes, COLUMNS[:2]):
            y = np.mean([np.asarray(c[key][:length], dtype=float) for _, c in runs], axis=0)
            ax.plot(k, y, color=color, lw=1.2, label=f"{label} ({len(runs)} runs)")
        for j, (_, c) in enumerate(runs):
            ev = np.asarray(c["eval_return"][:length], dtype=float)
            ok = np.isfinite(ev)
            axes[2].plot(k[ok], ev[ok], color=color, lw=0.8, alpha=0.7,
                         label=label if j == 0 else None)
    axes[2].axhline(-100.0, color="k", lw=0.8, ls=":")
    finish_axes(axes[0], title=args.title, ylabel="pairs outside the span", legend=8)
    finish_axes(axes[1], ylabel="mean ALD residual / k(s,s)")
    finish_axes(axes[2], xlabel="iteration k", ylabel="eval return (100 episodes)", legend=8)
    save_figure(fig, args.out)


if __name__ == "__main__":
    main()
