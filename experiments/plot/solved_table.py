#!/usr/bin/python3
"""Gymnasium's "solved" over the seeds of experiment folders: one table row per folder, and with
--per-seed one line per run with its dips below the threshold.

  solved_table.py [--per-seed] "LABEL=RESULTS/EXPERIMENT[:param=value,...]" ...
  solved_table.py RESULTS/EXPERIMENT ...            (the folder name is the label)

The figures are summary.json's (rl::TrainingSummary computes them: solved at the first evaluation
of >= 100 episodes whose mean reaches the threshold, steps_to_solved its training env steps,
stays_solved when every later evaluation of the run stays at or above it). Runs written before
summary.json carried them (no steps_to_solved key) get the same definitions from metrics.csv's
eval_return. From metrics.csv come the dips: how many evaluations after the first solved one
fall below the threshold, the lowest, and the last iteration below it. Beside them, named as such,
the per-batch training figure (steps_to_threshold: the first iteration whose training episodes'
mean reaches the threshold).
"""
import argparse
import csv
import json
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import params_match, parse_folder_arg  # noqa: E402


def evaluations(run_dir):
    """(iteration, env_steps, eval_return) of every evaluated iteration, in order."""
    with open(os.path.join(run_dir, "metrics.csv")) as f:
        rows = [(int(r["iteration"]), int(float(r["env_steps"])), float(r["eval_return"]))
                for r in csv.DictReader(f) if r.get("eval_return") not in (None, "", "nan")]
    return [r for r in rows if not math.isnan(r[2])]


def figures(summary, run_dir):
    thr = summary.get("threshold")
    evals = evaluations(run_dir)
    f = {"seed": summary.get("seed"), "threshold": thr,
         "final_eval": summary.get("final_eval_return"),
         "final_greedy": summary.get("final_eval_greedy_return"),
         "batch_steps": summary.get("steps_to_threshold"),
         "wall": summary.get("wall_seconds"), "eval_seconds": summary.get("eval_seconds"),
         "last_iteration": evals[-1][0] if evals else None}
    if "steps_to_solved" in summary:
        f["steps"], f["iteration"] = summary["steps_to_solved"], summary.get("iteration_solved")
        f["stays"] = summary.get("stays_solved") is True
    else:  # results from before summary.json carried the figures: the same definitions
        first = next((e for e in evals if thr is not None and e[2] >= thr), None)
        f["steps"], f["iteration"] = (first[1], first[0]) if first else (None, None)
        f["stays"] = bool(first) and all(e[2] >= thr for e in evals if e[0] >= first[0])
    later = [e for e in evals if f["iteration"] is not None and e[0] > f["iteration"]]
    f["later"] = len(later)
    f["below"] = [e for e in later if e[2] < thr]
    f["lowest"] = min((e[2] for e in later), default=None)
    return f


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--per-seed", action="store_true", help="also one line per run")
    ap.add_argument("folders", nargs="+")
    args = ap.parse_args()
    rows = ["| method | runs | solved | median steps to solved | stays solved | lowest eval after "
            "solved (median) | final eval (median) | per-batch mean reached (median steps) |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    details = []
    for text in args.folders:
        label, path, wanted = parse_folder_arg(text, "solved_table", label_optional=True)
        figs = []
        for name in sorted(os.listdir(path)):
            run_dir = os.path.join(path, name)
            try:
                with open(os.path.join(run_dir, "summary.json")) as fh:
                    summary = json.load(fh)
            except (OSError, ValueError):
                continue
            if summary.get("status") != "complete" or not params_match(summary, wanted):
                continue
            figs.append(figures(summary, run_dir))
        if not figs:
            rows.append(f"| {label} | 0 | - | - | - | - | - | - |")
            continue
        solved = [f for f in figs if f["steps"] is not None]
        med = f"{statistics.median(f['steps'] for f in solved):,.0f}" if solved else "-"
        lows = [f["lowest"] for f in solved if f["lowest"] is not None]
        low = f"{statistics.median(lows):.1f}" if lows else "-"
        finals = [f["final_eval"] for f in figs if f["final_eval"] is not None]
        final = f"{statistics.median(finals):.1f}" if finals else "-"
        batch = [f["batch_steps"] for f in figs if f["batch_steps"] is not None]
        bmed = (f"{len(batch)}/{len(figs)} ({statistics.median(batch):,.0f})" if batch
                else f"0/{len(figs)}")
        n = len(figs)
        rows.append(f"| {label} | {n} | {len(solved)}/{n} | {med} | "
                    f"{sum(f['stays'] for f in figs)}/{n} | {low} | {final} | {bmed} |")
        for f in figs:
            line = (f"{label} seed {f['seed']}: steps_to_solved {f['steps']}, stays {f['stays']}, "
                    f"final eval {f['final_eval']} (greedy {f['final_greedy']})")
            if f["later"]:
                last = max(e[0] for e in f["below"]) if f["below"] else "-"
                line += (f"; {len(f['below'])}/{f['later']} later evaluations below "
                         f"{f['threshold']:g} (lowest {f['lowest']:.1f}), the last below at "
                         f"iteration {last} of {f['last_iteration']}")
            details.append(line)
    print("\n".join(rows))
    if args.per_seed:
        print("\n".join(details))


if __name__ == "__main__":
    main()
