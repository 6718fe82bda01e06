#!/usr/bin/env python3
"""Plots of an rkhs experiment folder, read only from its CSVs and summary.json files.

    plot_results.py RESULTS_DIR [--x iteration|env_steps] [--window 5]

RESULTS_DIR is results/<experiment> (or results/, to plot every experiment in it). Writes
RESULTS_DIR/plots/learning_curves.png (mean +- std over seeds of each iteration's return, raw and
moving average, one curve per setting), eval_curves.png when eval_return is recorded, and
heatmap_final_return.png / heatmap_steps_to_threshold.png when exactly two parameters besides
the seed are swept (e.g. schedule_c x schedule_power). Inverse-RL runs (kind irl-tabular, a
`gap` column) get gap.png instead: G(theta_i) - G* per iteration on a log scale, one thin line per
run and the median per setting.
"""
import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


class BrokenRun(Exception):
    """A run folder whose summary.json or metrics.csv cannot be read; the message names the file."""


def read_summary(path):
    try:
        with open(path, encoding="utf-8") as f:
            summary = json.load(f)
    except json.JSONDecodeError as e:
        raise BrokenRun(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})")
    except (OSError, UnicodeDecodeError) as e:
        raise BrokenRun(f"{path}: cannot be read ({e})")
    if not isinstance(summary, dict):
        raise BrokenRun(f"{path}: not a JSON object")
    if not isinstance(summary.get("params", {}), dict):
        raise BrokenRun(f"{path}: 'params' is not an object")
    return summary


def excerpt(text, limit=40):
    text = str(text)
    return text if len(text) <= limit else text[: limit - 8] + f"... ({len(text)} chars)"


def read_metrics(path, required):
    """The columns of metrics.csv as float arrays ('' and 'nan' are NaN); BrokenRun on a missing
    file or column, a row with the wrong number of fields, or a cell that is not a number."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise BrokenRun(f"{path}: cannot be read ({e})")
    if not rows:
        raise BrokenRun(f"{path}: empty (no header)")
    header = rows[0]
    missing = [c for c in required if c not in header]
    if missing:
        raise BrokenRun(f"{path}: missing column(s) {', '.join(missing)}")
    if len(rows) < 2:
        raise BrokenRun(f"{path}: no rows after the header")
    values = [[] for _ in header]
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise BrokenRun(f"{path}:{line}: {len(row)} fields, the header has {len(header)}")
        for k, cell in enumerate(row):
            cell = cell.strip()
            if cell in ("", "nan", "-nan"):
                values[k].append(math.nan)
                continue
            try:
                values[k].append(float(cell))
            except ValueError:
                raise BrokenRun(f"{path}:{line}: column '{header[k]}': '{excerpt(cell)}' is not a number")
    return {key: np.array(v) for key, v in zip(header, values)}


def read_runs(exp_dir):
    """(complete runs as (summary, columns), broken runs as messages, runs not complete)."""
    runs, broken, incomplete = [], [], 0
    for name in sorted(os.listdir(exp_dir)):
        run_dir = os.path.join(exp_dir, name)
        summary_path = os.path.join(run_dir, "summary.json")
        if name.startswith(".") or not os.path.isfile(summary_path):
            continue
        try:
            summary = read_summary(summary_path)
            if summary.get("status") != "complete":
                incomplete += 1
                continue
            metrics_path = os.path.join(run_dir, "metrics.csv")
            if not os.path.isfile(metrics_path):
                raise BrokenRun(f"{metrics_path}: missing")
            columns = read_metrics(metrics_path, ["iteration"])
            if ("mean_return" not in columns and "optimal_action_fraction" not in columns
                    and "gap" not in columns and "true_return" not in columns):
                raise BrokenRun(f"{metrics_path}: missing column mean_return")
        except BrokenRun as e:
            broken.append(str(e))
            continue
        runs.append((summary, columns))
    return runs, broken, incomplete


def setting_of(summary):
    params = {k: v for k, v in summary.get("params", {}).items() if k != "seed"}
    return tuple(sorted(params.items()))


def label_of(setting):
    if not setting:
        return "all runs"
    return ", ".join(f"{k}={v}" for k, v in setting)


def moving_average(y, window):
    out = np.full_like(y, np.nan)
    for i in range(len(y)):
        seg = y[max(0, i - window + 1): i + 1]
        seg = seg[~np.isnan(seg)]
        if len(seg):
            out[i] = seg.mean()
    return out


def stack(runs, key, x_key):
    """Aligns the runs of one setting on the iteration index; returns x, mean, std."""
    length = min(len(c[key]) for _, c in runs if key in c)
    ys = np.array([c[key][:length] for _, c in runs if key in c])
    xs = np.array([c[x_key][:length] for _, c in runs if x_key in c])
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(xs, axis=0), np.nanmean(ys, axis=0), np.nanstd(ys, axis=0)


def plot_curves(groups, key, x_key, window, title, path, ylabel):
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    for setting, runs in groups.items():
        if not all(key in c for _, c in runs):
            continue
        x, mean, std = stack(runs, key, x_key)
        smooth_runs = [(s, {**c, key: moving_average(c[key], window)}) for s, c in runs]
        _, smean, sstd = stack(smooth_runs, key, x_key)
        label = f"{label_of(setting)} (n={len(runs)})"
        line = axes[0].plot(x, mean, label=label, lw=1.2)[0]
        axes[0].fill_between(x, mean - std, mean + std, alpha=0.2, color=line.get_color())
        axes[1].plot(x, smean, label=label, lw=1.6, color=line.get_color())
        axes[1].fill_between(x, smean - sstd, smean + sstd, alpha=0.2, color=line.get_color())
    axes[0].set_title(f"{title}: raw (mean +- std over seeds)")
    axes[1].set_title(f"{title}: moving average (window {window})")
    for ax in axes:
        ax.set_xlabel(x_key.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[1].legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(path)


def running_mean(y):
    y = np.where(np.isnan(y), 0.0, y)
    return np.cumsum(y) / np.arange(1, len(y) + 1)


def plot_bandit(groups, name, path):
    """The seed's bandit figure: running average reward and running fraction of optimal-arm
    pulls against the step, mean +- std over seeds."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    for setting, runs in groups.items():
        label = f"{label_of(setting)} (n={len(runs)})"
        for ax, key in zip(axes, ("mean_reward", "optimal_action_fraction")):
            length = min(len(c[key]) for _, c in runs)
            ys = np.array([running_mean(c[key][:length]) for _, c in runs])
            x = np.array(runs[0][1]["env_steps"][:length])
            mean, std = ys.mean(axis=0), ys.std(axis=0)
            line = ax.plot(x, mean, label=label, lw=1.5)[0]
            ax.fill_between(x, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), alpha=0.15,
                            color=line.get_color())
    axes[0].set_title(f"{name}: average reward up to step t (mean +- std over seeds)")
    axes[1].set_title(f"{name}: fraction of optimal-arm pulls up to step t")
    for ax in axes:
        ax.set_xlabel("step t")
        ax.grid(alpha=0.3)
        ax.set_ylim(0, 1.02)
    axes[1].legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(path)


def plot_heatmaps(runs, out_dir):
    names = sorted({k for s, _ in runs for k in s.get("params", {}) if k != "seed"})
    if len(names) != 2:
        return
    a_name, b_name = names
    a_vals = sorted({s["params"][a_name] for s, _ in runs})
    b_vals = sorted({s["params"][b_name] for s, _ in runs})
    fields = [("final_mean_return", "final return (mean over seeds)", np.nanmean),
              ("steps_to_threshold", "env steps to threshold (median; blank: not reached)", np.nanmedian)]
    if any("optimal_action_fraction" in s for s, _ in runs):
        fields = [("average_reward", "average reward over the run (mean over seeds)", np.nanmean),
                  ("optimal_action_fraction", "fraction of optimal-arm pulls (mean over seeds)", np.nanmean)]
    for field, title, reducer in fields:
        grid = np.full((len(a_vals), len(b_vals)), np.nan)
        for i, a in enumerate(a_vals):
            for j, b in enumerate(b_vals):
                vals = [s.get(field) for s, _ in runs
                        if s["params"][a_name] == a and s["params"][b_name] == b]
                vals = [np.nan if v is None else float(v) for v in vals]
                if vals and not all(np.isnan(vals)):
                    grid[i, j] = reducer(vals)
        fig, ax = plt.subplots(figsize=(1.2 * len(b_vals) + 3, 0.8 * len(a_vals) + 2))
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(b_vals)), [str(v) for v in b_vals])
        ax.set_yticks(range(len(a_vals)), [str(v) for v in a_vals])
        ax.set_xlabel(b_name)
        ax.set_ylabel(a_name)
        for i in range(len(a_vals)):
            for j in range(len(b_vals)):
                if not np.isnan(grid[i, j]):
                    text = f"{grid[i, j]:.2f}" if abs(grid[i, j]) < 10 else f"{grid[i, j]:.0f}"
                    ax.text(j, i, text, ha="center", va="center", color="w", fontsize=8)
        ax.set_title(title, fontsize=10)
        fig.colorbar(im, ax=ax)
        fig.tight_layout()
        path = os.path.join(out_dir, f"heatmap_{field}.png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        print(path)


def plot_gap(groups, name, path):
    """G - G* per iteration, log scale (gaps at or below round-off drawn at 1e-16)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, (setting, members) in enumerate(sorted(groups.items())):
        color = f"C{k % 10}"
        curves = []
        for _, c in members:
            y = np.maximum(np.asarray(c["gap"], dtype=float), 1e-16)
            ax.plot(c["iteration"], y, color=color, alpha=0.3, linewidth=0.8)
            curves.append(y)
        n = min(len(y) for y in curves)
        median = np.median(np.vstack([y[:n] for y in curves]), axis=0)
        ax.plot(np.arange(n), median, color=color, linewidth=2,
                label=f"{label_of(setting)} (median of n={len(members)})")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("G(theta_i) - G*")
    ax.set_title(name)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_irl(groups, name, out_dir):
    """irl-continuous: the learned policy's true return against IRL iteration and env steps
    (mean +- std over seeds, expert and random-policy returns as reference lines), the
    discriminator's log-loss, KL between successive policies and the reward's RKHS norm, and
    table.md: the final true return as a fraction of the expert's per setting."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    refs = {}
    for k, (setting, runs) in enumerate(sorted(groups.items())):
        color = f"C{k % 10}"
        label = f"{label_of(setting)} (n={len(runs)})"
        for ax, x_key in zip(axes, ("iteration", "env_steps")):
            x, mean, std = stack(runs, "true_return", x_key)
            ax.plot(x, mean, color=color, lw=1.5, label=label)
            ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.15)
        for _, c in runs:
            refs.setdefault("expert", []).append(np.nanmean(c["expert_return"]))
            refs.setdefault("random", []).append(np.nanmean(c["random_return"]))
    for ax, x_key in zip(axes, ("IRL iteration", "env steps")):
        for key, style in (("expert", "k--"), ("random", "k:")):
            if key in refs:
                v = float(np.mean(refs[key]))
                ax.axhline(v, color="k", ls=style[1:], lw=1, label=f"{key} policy ({v:.1f})")
        ax.set_xlabel(x_key)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("true environment return (training episodes)")
    axes[0].set_title(f"{name}: true return per IRL iteration")
    axes[1].set_title(f"{name}: true return against env steps")
    axes[1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    path = os.path.join(out_dir, "irl_return.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(path)

    keys = [("disc_log_loss", "discriminator log-loss"), ("kl", "KL(pi_j || pi_{j-1})"),
            ("reward_rkhs_norm", "reward RKHS norm")]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for k, (setting, runs) in enumerate(sorted(groups.items())):
        color = f"C{k % 10}"
        for ax, (key, title) in zip(axes, keys):
            x, mean, std = stack(runs, key, "iteration")
            ax.plot(x, mean, color=color, lw=1.4, label=label_of(setting))
            ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.15)
            ax.set_title(title)
            ax.set_xlabel("IRL iteration")
            ax.grid(alpha=0.3)
    axes[1].set_yscale("log")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(out_dir, "irl_diagnostics.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(path)

    lines = ["| setting | seeds | final true return (mean +- std) | fraction of expert | "
             "seeds >= 0.95 (CartPole) / 0.90 | env steps to 95% (median) |",
             "|---|---|---|---|---|---|"]
    for setting, runs in sorted(groups.items()):
        finals = np.array([s.get("final_mean_return") or np.nan for s, _ in runs], dtype=float)
        fracs = np.array([s.get("fraction_of_expert") or np.nan for s, _ in runs], dtype=float)
        target = 0.95 if runs[0][0].get("env") == "cartpole" else 0.90
        steps = []
        for s, c in runs:
            ok = np.where(c["true_return"] >= 0.95 * s["expert_return"])[0] if s["expert_return"] > 0 \
                else np.where(c["true_return"] >= s["expert_return"] / 0.95)[0]
            if len(ok):
                steps.append(c["env_steps"][ok[0]])
        med = f"{np.median(steps):.0f} ({len(steps)}/{len(runs)})" if steps else f"- (0/{len(runs)})"
        lines.append(f"| {label_of(setting)} | {len(runs)} | {np.nanmean(finals):.1f} +- "
                     f"{np.nanstd(finals):.1f} | {np.nanmean(fracs):.3f} | "
                     f"{int(np.sum(fracs >= target))}/{len(runs)} | {med} |")
    path = os.path.join(out_dir, "table.md")
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
    print(path)


def plot_experiment(exp_dir, x_key, window):
    runs, broken, incomplete = read_runs(exp_dir)
    if broken:
        # Listed and left out: the legends' n counts only the runs that are plotted.
        print(f"plot: {exp_dir}: {len(broken)} broken run(s) excluded:", file=sys.stderr)
        for message in broken:
            print(f"  {message}", file=sys.stderr)
    if incomplete:
        print(f"plot: {exp_dir}: {incomplete} run(s) not complete (failed), not plotted", file=sys.stderr)
    if not runs:
        print(f"plot: {exp_dir}: no complete runs to plot", file=sys.stderr)
        return False
    out_dir = os.path.join(exp_dir, "plots")
    os.makedirs(out_dir, exist_ok=True)
    groups = {}
    for s, c in runs:
        groups.setdefault(setting_of(s), []).append((s, c))
    name = runs[0][0].get("experiment", os.path.basename(exp_dir))
    bandit = "optimal_action_fraction" in runs[0][1]
    if "gap" in runs[0][1]:
        plot_gap(groups, name, os.path.join(out_dir, "gap.png"))
        return True
    if "true_return" in runs[0][1]:
        plot_irl(groups, name, out_dir)
        return True
    if bandit:
        plot_bandit(groups, name, os.path.join(out_dir, "learning_curves.png"))
    else:
        plot_curves(groups, "mean_return", x_key, window, name,
                    os.path.join(out_dir, "learning_curves.png"), "mean return of finished episodes")
    if all("eval_return" in c and not np.all(np.isnan(c["eval_return"])) for _, c in runs):
        plot_curves(groups, "eval_return", x_key, window, name + " (evaluation episodes)",
                    os.path.join(out_dir, "eval_curves.png"), "evaluation return")
    if len(groups) > 1 and len({k for s, _ in runs for k in s.get("params", {}) if k != "seed"}) >= 1:
        plot_heatmaps(runs, out_dir)
    return True


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results_dir")
    parser.add_argument("--x", default="iteration", choices=["iteration", "env_steps"])
    parser.add_argument("--window", type=int, default=5)
    args = parser.parse_args()
    if not os.path.isdir(args.results_dir):
        sys.exit(f"plot: {args.results_dir}: not a directory")
    has_runs = any(os.path.isfile(os.path.join(args.results_dir, d, "summary.json"))
                   for d in os.listdir(args.results_dir))
    dirs = [args.results_dir] if has_runs else [
        os.path.join(args.results_dir, d) for d in sorted(os.listdir(args.results_dir))
        if os.path.isdir(os.path.join(args.results_dir, d))]
    ok = []
    for d in dirs:
        try:
            ok.append(plot_experiment(d, args.x, args.window))
        except Exception as e:  # one line naming the folder, never a traceback
            sys.exit(f"plot: {d}: {type(e).__name__}: {excerpt(e, 200)}")
    if not any(ok):
        sys.exit(f"plot: no complete runs under {args.results_dir}")


if __name__ == "__main__":
    main()
