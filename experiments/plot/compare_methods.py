#!/usr/bin/python3
"""Methods side by side: training return against env steps and against wall seconds, one figure.

  compare_methods.py --out FIG.png [--table TABLE.md] [--title T] [--window 5]
                     [--metric mean_return|eval_return] [--x env_steps|gradient_steps]
                     "LABEL=RESULTS/EXPERIMENT[:param=value,...]" ...

Each argument is one curve: the complete runs of an experiment folder (rkhs sweep's layout),
optionally only those whose summary.json params match (e.g. env_backend=box2d). A run's
mean_return is smoothed over `window` iterations; runs that stopped early (ppo-clip's
stop_patience, after staying solved) keep their last smoothed value to the end of the axis,
so the mean over seeds is over every seed at every x. The band is +- one standard deviation.
The table gives, per curve: seeds that reached the threshold on the per-batch training mean
(an iteration's training mean return >= threshold: summary.json's steps_to_threshold) and whose
batches stayed there (steps_batch_stays: every later iteration of the run at or above it), the
medians of those env steps and of the wall seconds to the threshold over the seeds that reached
it; then Gymnasium's evaluation-based criterion, over the seeds it applies to (evaluated with
>= 100 episodes: stays_solved not null): seeds solved (an evaluation's mean >= threshold), the
median training env steps to solved (steps_to_solved) and the seeds that stay solved (every later
evaluation >= threshold); and the median training speed in env steps/s (env_steps /
(train_seconds - eval_seconds)). The curves are the per-batch training means, or with --metric eval_return the evaluations
(each run's evaluated iterations, linearly between them; a run's last evaluation carried to the
end of the axis).
"""
import argparse
import os
import sys
import warnings

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import print_table  # noqa: E402
from plot_results import moving_average, read_labeled_runs  # noqa: E402  (the one run reader)


def parse_curve(text):
    return read_labeled_runs(text, "compare_methods")


def curve(runs, x_key, grid, window, metric="mean_return"):
    ys = []
    for _, c in runs:
        x = c[x_key]
        # The per-batch training means are smoothed; evaluations (eval_return: NaN on iterations
        # without one) are drawn as they are, between the evaluated iterations.
        y = (moving_average(c[metric], window) if metric == "mean_return"
             else np.asarray(c[metric], dtype=float))
        ok = ~np.isnan(y)
        if not ok.any():
            continue
        x, y = x[ok], y[ok]
        # Before the first point: nan; after the last: the last value (early-stopped runs).
        yi = np.interp(grid, x, y, left=np.nan, right=y[-1])
        ys.append(yi)
    ys = np.array(ys)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # grid points before every run's start
        return np.nanmean(ys, axis=0), np.nanstd(ys, axis=0)


def median_or_dash(values, fmt):
    values = [v for v in values if v is not None]
    return fmt(float(np.median(values))) if values else "-"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("curves", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--table")
    ap.add_argument("--title", default="")
    ap.add_argument("--window", type=int, default=5)
    ap.add_argument("--metric", choices=["mean_return", "eval_return"], default="mean_return",
                    help="the curves: per-batch training means (smoothed) or the evaluations")
    ap.add_argument("--x", choices=["env_steps", "gradient_steps"], default="env_steps",
                    help="the left panel's x-axis: training env steps, or gradient steps (an "
                         "offline iTRPO run collects none)")
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = [parse_curve(c) for c in args.curves]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    threshold = None
    for x_key, ax, xlabel in [(args.x, axes[0], args.x.replace("_", " ")),
                              ("wall_seconds", axes[1], "wall seconds (training)")]:
        for label, runs in curves:
            lo = min(c[x_key][0] for _, c in runs)
            hi = max(c[x_key][-1] for _, c in runs)
            grid = np.geomspace(max(lo, 1e-3), hi, 300)
            mean, sd = curve(runs, x_key, grid, args.window, args.metric)
            line, = ax.plot(grid, mean, label=f"{label} ({len(runs)} seeds)")
            ax.fill_between(grid, mean - sd, mean + sd, color=line.get_color(), alpha=0.2)
            threshold = threshold or runs[0][0].get("threshold")
        if threshold is not None:
            ax.axhline(threshold, color="gray", linestyle=":", label=f"threshold {threshold:g}")
        ax.set_xscale("log")
        ax.set_xlabel(xlabel + " (log)")
        ax.set_ylabel(f"per-batch training mean return ({args.window}-iteration moving average)"
                      if args.metric == "mean_return" else "evaluation mean return")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(args.title)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"compare_methods: wrote {args.out}")

    lines = ["| method | seeds | batch reached | batch stayed | median env steps to threshold "
             "(batch) | median env steps batch stays from | median wall s to threshold (batch) | "
             "solved (eval) | median training env steps to solved | stays solved (eval) | "
             "median env steps/s |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, runs in curves:
        s = [r[0] for r in runs]
        reached = [x.get("steps_to_threshold") for x in s]
        stayed = [x.get("steps_batch_stays") for x in s]
        judged = [x for x in s if isinstance(x.get("stays_solved"), bool)]
        solved = [x.get("steps_to_solved") for x in judged]
        n_solved = sum(v is not None for v in solved)
        n_stays = sum(bool(x["stays_solved"]) for x in judged)
        eval_cols = (f"{n_solved}/{len(judged)} | "
                     f"{median_or_dash(solved, lambda v: f'{v:,.0f}')} | {n_stays}/{len(judged)}"
                     if judged else "- | - | -")
        wall = [x.get("wall_seconds_to_threshold") for x in s]
        speed = []
        for x in s:
            # Training time: the evaluation episodes' seconds excluded (100-episode evaluations
            # at every iteration can be 90% of a run).
            sec = (x.get("train_seconds") or x.get("wall_seconds") or 0) - (x.get("eval_seconds") or 0)
            if sec > 0:
                speed.append(x.get("env_steps", 0) / sec)
        lines.append(
            f"| {label} | {len(s)} | {sum(v is not None for v in reached)}/{len(s)} | "
            f"{sum(v is not None for v in stayed)}/{len(s)} | "
            f"{median_or_dash(reached, lambda v: f'{v:,.0f}')} | "
            f"{median_or_dash(stayed, lambda v: f'{v:,.0f}')} | "
            f"{median_or_dash(wall, lambda v: f'{v:.2f}')} | {eval_cols} | "
            f"{median_or_dash(speed or [None], lambda v: f'{v:,.0f}')} |")
    print_table(lines, args.table)


if __name__ == "__main__":
    main()
