#!/usr/bin/python3
"""Continuous IRL updates side by side: true return and the reward's size against IRL iteration.

  irl_family.py --out FIG.png [--table TABLE.md] "LABEL=RESULTS/EXPERIMENT[:param=value,...]" ...

Each argument is one curve: the complete irl-continuous runs of an experiment folder (rkhs
sweep's layout) whose summary.json params match. Left: the true (environment) return of the
training episodes of each IRL iteration, mean +- one standard deviation over the runs; right:
the learned reward's kernel centres (metrics.csv reward_centers), the mean over the runs. The
table gives per curve the runs, the final true return (summary.json final_mean_return: the last
10 training episodes; with --metric eval_return the last evaluation) as mean +- std and as a
fraction of the expert's return (R_expert / R for negative returns), the seeds at >= 0.95 of
the expert (--goal sets the fraction), and the centres at the last IRL iteration.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import finish_axes, print_table, save_figure  # noqa: E402
from plot_results import read_labeled_runs  # noqa: E402  (the one run reader)


def stack(runs, key):
    """Rows of `key` over the runs, cut to the shortest run."""
    cols = [np.asarray(c[key], dtype=float) for _, c in runs]
    n = min(len(v) for v in cols)
    return np.vstack([v[:n] for v in cols])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--table")
    ap.add_argument("--metric", choices=["true_return", "eval_return"], default="true_return",
                    help="the return curve and the final figure: the training episodes' "
                         "(summary final_mean_return) or the evaluations' (the last evaluation)")
    ap.add_argument("--goal", type=float, default=0.95,
                    help="the fraction of the expert's return a seed must reach to be counted")
    ap.add_argument("curves", nargs="+")
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r, ax_c) = plt.subplots(1, 2, figsize=(11, 4))
    lines = [f"| curve | runs | final true return | fraction of expert | seeds >= {args.goal:g} | "
             "reward centres at the end |", "|---|---|---|---|---|---|"]
    for i, text in enumerate(args.curves):
        label, runs = read_labeled_runs(text, "irl_family",
                                        columns=("iteration", args.metric, "reward_centers"))
        color = f"C{i % 10}"
        it = stack(runs, "iteration")[0]
        ret = stack(runs, args.metric)
        if args.metric == "eval_return":  # evaluated iterations only (NaN rows elsewhere)
            keep = ~np.isnan(ret).all(axis=0)
            it_r, ret = it[keep], ret[:, keep]
            final = ret[:, -1]
        else:
            it_r = it
            final = np.array([s.get("final_mean_return", np.nan) for s, _ in runs], dtype=float)
        mean, sd = np.nanmean(ret, axis=0), np.nanstd(ret, axis=0)
        ax_r.plot(it_r, mean, color=color, label=label)
        ax_r.fill_between(it_r, mean - sd, mean + sd, color=color, alpha=0.12)
        ax_c.plot(it, stack(runs, "reward_centers").mean(axis=0), color=color, label=label)
        expert = np.array([s.get("expert_return", np.nan) for s, _ in runs], dtype=float)
        # As good as the expert = 1; for negative returns (Acrobot) R_expert / R.
        frac = np.where(expert > 0, final / expert, expert / final)
        lines.append(f"| {label} | {len(runs)} | {np.nanmean(final):.1f} +- {np.nanstd(final):.1f} | "
                     f"{np.nanmean(frac):.3f} | {int(np.sum(frac >= args.goal))}/{len(runs)} | "
                     f"{stack(runs, 'reward_centers')[:, -1].mean():.0f} |")
    finish_axes(ax_r, title="true return (training episodes)" if args.metric == "true_return"
                else "true return (evaluations)", xlabel="IRL iteration",
                ylabel="return")
    finish_axes(ax_c, title="learned reward: kernel centres", xlabel="IRL iteration",
                ylabel="centres", yscale="log")
    ax_r.legend(fontsize=7)
    save_figure(fig, args.out)
    print_table(lines, args.table)


if __name__ == "__main__":
    main()
