#!/usr/bin/env python3
"""Sample-complexity plots and slope table of an rkhs experiment of kind sample-complexity.

    sample_complexity.py RESULTS_DIR [--min-n N] [--max-n N] [--bootstrap B]

Reads every complete run's summary.json (one n, one repetition; estimators closed_form, kgd,
kgd_long with l2_error and linf_error). For each (d, estimator) it fits log error = a + b
log n by least squares over all runs, with a 95% bootstrap interval for b (runs resampled with
replacement within each n, B times; percentile interval). Writes RESULTS_DIR/plots/:
  sample_complexity.png  log-log error against n, L2 and L-infinity panels, the geometric mean
                         over repetitions with its 10-90% range, the fitted lines, and the
                         theory's slope drawn through the closed form's first point (dashed);
  linf_vs_l2.png         the open problem (a): L-infinity against L2 error of the same fits,
                         with the fitted exponent k of linf ~ l2^k;
  slopes.md / slopes.json  the table (regime, d, kernel, estimator, slopes and intervals,
                         theory slope, linf-vs-l2 exponent, fit seconds at the largest n).
"""
import argparse
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import finish_axes, plots_dir, save_figure  # noqa: E402

ESTIMATORS = ["closed_form", "kgd", "kgd_long"]


def has_summary_flag(exp_dir, key):
    """True if the first readable run summary.json under exp_dir has a true `key`."""
    for name in sorted(os.listdir(exp_dir)):
        path = os.path.join(exp_dir, name, "summary.json")
        if os.path.isfile(path):
            try:
                with open(path, encoding="utf-8") as f:
                    return bool(json.load(f).get(key, False))
            except (OSError, ValueError):
                continue
    return False


def is_sample_complexity(exp_dir):
    return has_summary_flag(exp_dir, "sample_complexity")


def fit_slope(n, err, bootstrap=2000, seed=0):
    """Least-squares slope of log err on log n, and its 95% bootstrap interval (resampling the
    points within each distinct n). Returns (slope, low, high, intercept)."""
    n = np.asarray(n, dtype=float)
    err = np.asarray(err, dtype=float)
    x, y = np.log(n), np.log(err)
    if len(np.unique(x)) < 2:
        raise ValueError("a slope needs at least two distinct n")
    b, a = np.polyfit(x, y, 1)
    groups = [np.flatnonzero(x == v) for v in np.unique(x)]
    rng = np.random.default_rng(seed)
    slopes = np.empty(bootstrap)
    for k in range(bootstrap):
        idx = np.concatenate([g[rng.integers(0, len(g), len(g))] for g in groups])
        slopes[k] = np.polyfit(x[idx], y[idx], 1)[0]
    low, high = np.percentile(slopes, [2.5, 97.5])
    return float(b), float(low), float(high), float(a)


def read_runs(exp_dir):
    runs = []
    for name in sorted(os.listdir(exp_dir)):
        path = os.path.join(exp_dir, name, "summary.json")
        if name.startswith(".") or not os.path.isfile(path):
            continue
        try:
            with open(path, encoding="utf-8") as f:
                s = json.load(f)
        except (OSError, ValueError) as e:
            print(f"plot: {path}: cannot be read ({e}), excluded", file=sys.stderr)
            continue
        if s.get("status") == "complete" and s.get("sample_complexity"):
            runs.append(s)
    return runs


def series(runs, dim, estimator, metric, min_n, max_n=None):
    n, e = [], []
    for s in runs:
        est = s["estimators"].get(estimator)
        if s["dim"] != dim or est is None or est.get(metric) is None or s["n"] < min_n:
            continue
        if max_n is not None and s["n"] > max_n:
            continue
        n.append(s["n"])
        e.append(est[metric])
    return np.array(n, dtype=float), np.array(e, dtype=float)


def geometric_summary(n, e):
    ns = np.unique(n)
    mid = np.array([math.exp(np.mean(np.log(e[n == v]))) for v in ns])
    lo = np.array([np.percentile(e[n == v], 10) for v in ns])
    hi = np.array([np.percentile(e[n == v], 90) for v in ns])
    return ns, mid, lo, hi


def plot_experiment(exp_dir, min_n=0, bootstrap=2000, max_n=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = read_runs(exp_dir)
    if not runs:
        print(f"plot: {exp_dir}: no complete sample-complexity runs", file=sys.stderr)
        return False
    out_dir = plots_dir(exp_dir)
    name = runs[0].get("experiment", os.path.basename(exp_dir))
    dims = sorted({s["dim"] for s in runs})
    colors = {"closed_form": "tab:blue", "kgd": "tab:red", "kgd_long": "tab:green"}
    markers = ["o", "s", "^", "D"]
    rows = []
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    fig2, ax2 = plt.subplots(figsize=(6, 5))
    for di, dim in enumerate(dims):
        theory = next(s["theory_slope"] for s in runs if s["dim"] == dim)
        for est in ESTIMATORS:
            row = {"regime": runs[0]["regime"], "dim": dim, "kernel": runs[0]["kernel"],
                   "estimator": est, "theory_slope": theory}
            have = False
            for ax, metric in zip(axes, ["l2_error", "linf_error"]):
                n, e = series(runs, dim, est, metric, min_n, max_n)
                if len(np.unique(n)) < 2:
                    continue
                have = True
                b, low, high, a = fit_slope(n, e, bootstrap)
                key = "l2" if metric == "l2_error" else "linf"
                row.update({f"{key}_slope": b, f"{key}_low": low, f"{key}_high": high,
                            f"{key}_points": int(len(n)), "n_min": int(n.min()),
                            "n_max": int(n.max())})
                ns, mid, lo, hi = geometric_summary(n, e)
                ax.errorbar(ns, mid, yerr=[mid - lo, hi - mid], fmt=markers[di % 4], color=colors[est],
                            capsize=2, ms=4,
                            label=f"d={dim} {est}: slope {b:.3f} [{low:.3f}, {high:.3f}]")
                xx = np.array([ns.min(), ns.max()])
                ax.plot(xx, np.exp(a) * xx ** b, "-", color=colors[est], lw=1)
                if est == "closed_form":
                    ax.plot(xx, mid[0] * (xx / xx[0]) ** theory, "--", color="k", lw=1,
                            label=f"d={dim} theory slope {theory:.3f}" if metric == "l2_error"
                            else f"d={dim} L2 theory slope {theory:.3f} (no L-inf theory)")
            if not have:
                continue
            n2, l2 = series(runs, dim, est, "l2_error", min_n, max_n)
            n3, li = series(runs, dim, est, "linf_error", min_n, max_n)
            if len(l2) == len(li) and len(l2) > 2:
                k, c = np.polyfit(np.log(l2), np.log(li), 1)
                row["linf_vs_l2_exponent"] = float(k)
                if est == "closed_form":
                    ax2.loglog(l2, li, markers[di % 4], color=colors[est], ms=3, alpha=0.5,
                               label=f"d={dim}: linf ~ l2^{k:.2f}")
                    xx = np.array([l2.min(), l2.max()])
                    ax2.plot(xx, np.exp(c) * xx ** k, "-", color="k", lw=1)
            secs = [s["estimators"][est]["fit_seconds"] for s in runs
                    if s["dim"] == dim and est in s["estimators"] and s["n"] == row.get("n_max")]
            row["fit_seconds_at_n_max"] = float(np.median(secs)) if secs else None
            rows.append(row)
    for ax, title in zip(axes, ["L2(nu) error (fresh samples)", "L-infinity error (grid)"]):
        ax.set_xscale("log", base=2)
        finish_axes(ax, title, "n (transitions)", title, yscale="log", which="both", legend=6)
    fig.suptitle(f"{name}: error against n (geometric mean over repetitions, 10-90% bars)")
    save_figure(fig, os.path.join(out_dir, "sample_complexity.png"), dpi=120, announce=False)
    finish_axes(ax2, f"{name}: L-inf against L2 (closed form)", "L2 error", "L-infinity error",
                which="both", legend=7)
    save_figure(fig2, os.path.join(out_dir, "linf_vs_l2.png"), dpi=120, announce=False)
    with open(os.path.join(out_dir, "slopes.json"), "w", encoding="utf-8") as f:
        json.dump(rows, f, indent=1)
    lines = ["| regime | d | kernel | estimator | n | L2 slope (95% CI) | Linf slope (95% CI) | theory L2 slope | Linf ~ L2^k |",
             "|---|---|---|---|---|---|---|---|---|"]

    def cell(r, key):
        if f"{key}_slope" not in r:
            return "-"
        return f"{r[key + '_slope']:.3f} ({r[key + '_low']:.3f}, {r[key + '_high']:.3f})"

    for r in rows:
        k = r.get("linf_vs_l2_exponent")
        lines.append(f"| {r['regime']} | {r['dim']} | {r['kernel']} | {r['estimator']} | "
                     f"{r.get('n_min', '-')}-{r.get('n_max', '-')} | {cell(r, 'l2')} | "
                     f"{cell(r, 'linf')} | {r['theory_slope']:.3f} | "
                     f"{'-' if k is None else f'{k:.2f}'} |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(out_dir, "slopes.md"), "w", encoding="utf-8") as f:
        f.write(text)
    print(text)
    return True


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results_dir")
    parser.add_argument("--min-n", type=int, default=0, help="fit only n >= this")
    parser.add_argument("--max-n", type=int, default=None, help="fit only n <= this")
    parser.add_argument("--bootstrap", type=int, default=2000)
    args = parser.parse_args()
    if not plot_experiment(args.results_dir, args.min_n, args.bootstrap, args.max_n):
        sys.exit(1)


if __name__ == "__main__":
    main()
