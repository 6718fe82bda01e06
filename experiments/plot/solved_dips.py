#!/usr/bin/python3
"""Per seed of experiment folders evaluated with >= 100 episodes: the evaluation-based figures of
summary.json (steps_to_solved, stays_solved, final sampled / greedy evaluation, wall and
evaluation seconds) and, from metrics.csv, how often the evaluations after the first solved one
fall below the threshold, how low, and the last iteration below it (after which every
evaluation of the run is at or above the threshold).

  solved_dips.py RESULTS/EXPERIMENT ...
"""
import csv
import glob
import json
import math
import os
import statistics
import sys


def main(folders):
    for exp in folders:
        runs = []
        for path in sorted(glob.glob(os.path.join(exp, "*", "summary.json"))):
            with open(path) as f:
                s = json.load(f)
            if s.get("status") == "complete":
                runs.append((s, os.path.dirname(path)))
        if not runs:
            print(f"{exp}: no complete runs")
            continue
        solved = [s["steps_to_solved"] for s, _ in runs if s.get("steps_to_solved") is not None]
        walls = [s["wall_seconds"] for s, _ in runs]
        print(f"{os.path.basename(os.path.normpath(exp))}: {len(runs)} seeds, solved "
              f"{len(solved)}/{len(runs)}, median steps_to_solved "
              f"{statistics.median(solved) if solved else '-'}, stays solved "
              f"{sum(s.get('stays_solved') is True for s, _ in runs)}/{len(runs)}, wall per seed "
              f"median {statistics.median(walls):.0f} s ({min(walls):.0f}-{max(walls):.0f})")
        for s, run_dir in runs:
            line = (f"  seed {s['seed']}: steps_to_solved {s.get('steps_to_solved')}, stays "
                    f"{s.get('stays_solved')}, final eval {s.get('final_eval_return')} (greedy "
                    f"{s.get('final_eval_greedy_return')}), wall {s['wall_seconds']:.0f} s "
                    f"(evaluation {s.get('eval_seconds', 0):.0f} s)")
            if s.get("iteration_solved") is not None:
                with open(os.path.join(run_dir, "metrics.csv")) as f:
                    rows = [(int(r["iteration"]), float(r["eval_return"])) for r in csv.DictReader(f)]
                rows = [(k, v) for k, v in rows if not math.isnan(v)]
                later = [v for k, v in rows if k > s["iteration_solved"]]
                below = [k for k, v in rows if v < s["threshold"]]
                if later:
                    line += (f"; {sum(v < s['threshold'] for v in later)}/{len(later)} later "
                             f"evaluations below {s['threshold']:g} (lowest {min(later):.1f}), "
                             f"the last below at iteration {max(below) if below else '-'} of "
                             f"{s['iterations']}")
            print(line)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
