#!/usr/bin/python3
"""Gymnasium's "solved" over the seeds of experiment folders, from each run's metrics.csv.

  solved_table.py [--to K] [--threshold T] [--markdown] "LABEL=RESULTS/EXPERIMENT[:param=value]" ...
  solved_table.py RESULTS/EXPERIMENT ...            (the folder name is the label)

A run is solved at the first evaluation (a finite eval_return: the mean of the run's evaluation
episodes, which the target configs set to 100) at or above the threshold; its training steps to
solved are that iteration's env_steps (evaluation episodes are not training steps). It stays
solved when every later evaluation up to iteration K (--to; default the run's last) is at or
above the threshold; a run that ended before K does not stay solved to K. The per-batch figures
beside them are the training episodes' means (mean_return), named as such. The threshold is
summary.json's (the environment's: CartPole 475, Acrobot -100) unless --threshold is given.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_results import read_runs  # noqa: E402  (the one run reader)


def parse(text):
    label, sep, rest = text.partition("=")
    if not sep:
        label, rest = os.path.basename(os.path.normpath(text)), text
    path, _, filters = rest.partition(":")
    wanted = dict(item.split("=", 1) for item in filter(None, filters.split(",")))
    if not os.path.isdir(path):
        sys.exit(f"solved_table: {path}: not a directory")
    return label, path, wanted


def matches(summary, wanted):
    params = summary.get("params", {})
    return all(str(params.get(k)) == v for k, v in wanted.items())


def run_figures(summary, cols, threshold, to):
    it = np.asarray(cols["iteration"], dtype=float)
    steps = np.asarray(cols["env_steps"], dtype=float)
    ev = np.asarray(cols.get("eval_return", [np.nan] * len(it)), dtype=float)
    batch = np.asarray(cols.get("mean_return", [np.nan] * len(it)), dtype=float)
    last = int(it[-1]) if len(it) else 0
    horizon = to if to else last
    keep = it <= horizon
    evaluated = keep & np.isfinite(ev)
    solved = np.flatnonzero(evaluated & (ev >= threshold))
    out = {"evaluations": int(evaluated.sum()), "last_iteration": last}
    if len(solved):
        first = solved[0]
        out["steps_to_solved"] = steps[first]
        later = evaluated.copy()
        later[:first] = False
        out["stays"] = bool(np.all(ev[later] >= threshold)) and last >= horizon
        out["min_after"] = float(np.min(ev[later]))
    else:
        out["steps_to_solved"] = None
        out["stays"] = False
        out["min_after"] = None
    b = np.flatnonzero(keep & np.isfinite(batch) & (batch >= threshold))
    out["batch_steps"] = steps[b[0]] if len(b) else None
    out["final_eval"] = float(ev[evaluated][-1]) if evaluated.any() else float("nan")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--to", type=int, default=0, help="stays solved up to this iteration")
    ap.add_argument("--threshold", type=float, default=None)
    ap.add_argument("--json", help="also write the per-run figures here")
    ap.add_argument("curves", nargs="+")
    args = ap.parse_args()
    rows = ["| method | runs | solved | median steps to solved | stays solved"
            f"{' to iteration ' + str(args.to) if args.to else ''} | lowest eval after solved "
            "(median) | final eval (median) | per-batch mean reached (median steps) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    dump = {}
    for text in args.curves:
        label, path, wanted = parse(text)
        runs, broken, incomplete = read_runs(path)
        for b in broken:
            print(f"solved_table: skipped {b}", file=sys.stderr)
        runs = [r for r in runs if matches(r[0], wanted)]
        if not runs:
            rows.append(f"| {label} | 0 | - | - | - | - | - | - |")
            continue
        figs = []
        for summary, cols in runs:
            thr = args.threshold if args.threshold is not None else summary.get("threshold")
            if thr is None:
                sys.exit(f"solved_table: {path}: no threshold in summary.json; pass --threshold")
            f = run_figures(summary, cols, float(thr), args.to)
            f["seed"] = summary.get("seed")
            figs.append(f)
        dump[label] = figs
        solved = [f for f in figs if f["steps_to_solved"] is not None]
        med = f"{np.median([f['steps_to_solved'] for f in solved]):,.0f}" if solved else "-"
        low = f"{np.median([f['min_after'] for f in solved]):.1f}" if solved else "-"
        final = f"{np.median([f['final_eval'] for f in figs]):.1f}"
        batch = [f["batch_steps"] for f in figs if f["batch_steps"] is not None]
        bmed = f"{len(batch)}/{len(figs)} ({np.median(batch):,.0f})" if batch else f"0/{len(figs)}"
        rows.append(f"| {label} | {len(figs)}{f' (+{incomplete} unfinished)' if incomplete else ''}"
                    f" | {len(solved)}/{len(figs)} | {med} | {sum(f['stays'] for f in figs)}/"
                    f"{len(figs)} | {low} | {final} | {bmed} |")
    print("\n".join(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dump, f, indent=1, default=float)


if __name__ == "__main__":
    main()
