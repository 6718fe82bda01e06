#!/usr/bin/env python3
"""The moto kind's comparison on Pendulum's swing-up (experiments/configs/moto_pendulum.toml):
the mean policy's evaluation return against training episodes, mean +- std over seeds per method,
the reference controller's return as a line, and a Markdown table (final return per seed and
method, MOTO's wins at the equal episode budget).

    python3 experiments/plot/moto_pendulum.py RESULTS_DIR OUT.png [--table OUT.md]

Reads RESULTS_DIR/<run>/summary.json and metrics.csv (columns episodes, eval_return). A failed run
enters with its rows up to the failure and its last evaluation, marked in the table.
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import finish_axes, print_table, read_metrics, read_summary, save_figure  # noqa: E402

METHODS = ["moto", "reps", "more"]
COLORS = {"moto": "C0", "reps": "C1", "more": "C2"}


def load(results):
    runs = {}
    for name in sorted(os.listdir(results)):
        run = os.path.join(results, name)
        summary_path = os.path.join(run, "summary.json")
        if not os.path.isfile(summary_path):
            continue
        s = read_summary(summary_path)
        if s.get("kind") != "moto":
            continue
        m = read_metrics(os.path.join(run, "metrics.csv"), ["episodes", "eval_return"])
        method = s.get("method", s.get("params", {}).get("method_name"))
        if s.get("status") == "failed":  # its rows up to the failure; the last evaluation
            s = dict(s, final_eval_return=float(m["eval_return"][-1]), failed=len(m["episodes"]))
        runs.setdefault(method, {})[int(s["seed"])] = (s, m)
    return runs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results")
    ap.add_argument("out")
    ap.add_argument("--table", default=None)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = load(args.results)
    if not runs:
        sys.exit(f"{args.results}: no moto runs")
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    references = []
    for method in METHODS:
        if method not in runs:
            continue
        members = list(runs[method].values())
        # Runs that stopped early (a REPS refit that collapsed) are NaN beyond their last row:
        # the band at each point is over the runs that reached it.
        longest = max(members, key=lambda r: len(r[1]["episodes"]))[1]
        n = len(longest["episodes"])
        x = longest["episodes"]
        y = np.full((len(members), n), np.nan)
        for i, (_, m) in enumerate(members):
            y[i, : len(m["eval_return"])] = m["eval_return"]
        mean, std = np.nanmean(y, axis=0), np.nanstd(y, axis=0)
        ax.plot(x, mean, color=COLORS[method], lw=1.6, label=f"{method} (mean ± std, {len(members)} seeds)")
        ax.fill_between(x, mean - std, mean + std, color=COLORS[method], alpha=0.18)
        references += [s["reference_return"] for s, _ in members if "reference_return" in s]
    ref = float(np.mean(references))
    ax.axhline(ref, color="k", ls="--", lw=1.0, label=f"energy + LQR controller ({ref:.1f})")
    finish_axes(ax, "Pendulum swing-up: mean policy's return (20 evaluation episodes)",
                "training episodes", "return", legend=8)
    save_figure(fig, args.out, dpi=120)

    seeds = sorted(set().union(*[set(v) for v in runs.values()]))
    final = {m: {sd: runs[m][sd][0]["final_eval_return"] for sd in runs.get(m, {})} for m in METHODS}
    lines = ["| seed | " + " | ".join(METHODS) + " | reference | MOTO best |",
             "|---:|" + "---:|" * len(METHODS) + "---:|:---:|"]
    wins = 0
    for sd in seeds:
        vals = [final[m].get(sd) for m in METHODS]
        ref_sd = next(runs[m][sd][0]["reference_return"] for m in METHODS
                      if sd in runs.get(m, {}) and "reference_return" in runs[m][sd][0])
        others = [v for m, v in zip(METHODS, vals) if m != "moto" and v is not None]
        best = vals[0] is not None and others and all(vals[0] > v for v in others)
        wins += bool(best)
        cells = []
        for m, v in zip(METHODS, vals):
            failed = runs.get(m, {}).get(sd, ({}, None))[0].get("failed")
            cells.append("—" if v is None else f"{v:.1f}" + (f" (failed after {failed} it.)" if failed else ""))
        lines.append(f"| {sd} | " + " | ".join(cells) + f" | {ref_sd:.1f} | {'yes' if best else 'no'} |")
    means = []
    for m in METHODS:
        v = np.array(list(final[m].values()), dtype=float)
        means.append(f"{v.mean():.1f} ± {v.std():.1f}" if v.size else "—")
    lines.append("| mean ± std | " + " | ".join(means) + f" | {ref:.1f} | {wins}/{len(seeds)} |")
    print_table(lines, args.table)


if __name__ == "__main__":
    main()
