#!/usr/bin/env python3
"""Plots of the open problems (b) and (c), read only from run folders' CSVs and JSON.

    open_problems.py RESULTS_DIR

RESULTS_DIR is results/<experiment>. Two kinds of folders:
  chain-mirror-descent runs (summary.json has "chain_mirror_descent"): writes plots/
    sample_rule.png  per schedule Delta_k = c k^-p (columns): the median over seeds (band: min to
                     max) of ||Q^pi_k - Q_hat_k||_inf over every action (solid) and weighted by
                     pi_k (dashed) against Delta_k (black), n_k, and E_nu[V* - V^pi_k], one colour
                     per sample-size setting;
    norms.png        ||f_k||_H, ||Q_hat_k||_H and the lower bounds on ||Q^pi_k||_H along k;
    sample_rule.md   the table: per setting, the iterations with the error below Delta_k (all
                     actions / pi_k-weighted / optimal action), final errors, total samples,
                     final value gap, sum_k 2 Delta_k eps_k / sum_k Delta_k.
  RKHS-PPO runs with the q_rkhs_norm column: plots/rkhs_norms.png, ||f_k||_H (solid, with the
    triangle bound dotted) and ||Q_hat_k||_H (dashed) along k per setting, and plots/norms.md.
plot_results.py (`rkhs plot`) calls plot_chain / plot_ppo_norms for these folders.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from plot_common import (finish_axes, median_band, plots_dir, read_metrics,  # noqa: E402
                         save_figure, write_lines)

COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown"]


def is_chain_mirror_descent(exp_dir):
    import sample_complexity
    return sample_complexity.has_summary_flag(exp_dir, "chain_mirror_descent")


def read_chain_runs(exp_dir):
    runs = []
    for name in sorted(os.listdir(exp_dir)):
        d = os.path.join(exp_dir, name)
        sp = os.path.join(d, "summary.json")
        if name.startswith(".") or not os.path.isfile(sp):
            continue
        with open(sp, encoding="utf-8") as f:
            s = json.load(f)
        if s.get("status") != "complete":
            continue
        runs.append((s, read_metrics(os.path.join(d, "metrics.csv"), [])))
    return runs


def sample_label(s):
    if s.get("sample_rule") == "constant":
        label = f"n_k = {s.get('sample_initial')}"
    else:
        label = f"{s.get('sample_rule')} (n_1 = {s.get('sample_initial')})"
    if s.get("actions", "policy") != "policy":
        label += f", a ~ {s['actions']}"
    return label


def step_label(s):
    c = s.get("step_scale", 1.0)
    p = s.get("step_power")
    return (f"Delta_k = k^-{p:g}" if c == 1.0 else f"Delta_k = {c:g} k^-{p:g}") if p is not None \
        else s.get("step_rule", "?")


# The panels along the iteration k: log scale, small titles, both tick grids.
K_AXES = {"xlabel": "iteration k", "yscale": "log", "fontsize": 9, "which": "both"}


def setting_bands(ax, per, settings, color, curves):
    """For each setting (in order) that `per` holds: the median band over its runs of each
    (column, line style, label suffix) in curves, in the setting's colour."""
    for t in settings:
        if t not in per:
            continue
        x = per[t][0][1]["iteration"]
        for column, style, suffix in curves:
            median_band(ax, x, [c[column] for _, c in per[t]], color[t], style, f"{t}{suffix}")


def group(runs, key):
    out = {}
    for s, c in runs:
        out.setdefault(key(s), []).append((s, c))
    return out


def plot_chain(exp_dir, plt):
    runs = read_chain_runs(exp_dir)
    if not runs:
        print(f"plot: {exp_dir}: no complete runs to plot", file=sys.stderr)
        return False
    out_dir = plots_dir(exp_dir)
    name = runs[0][0].get("experiment", os.path.basename(exp_dir))
    by_step = group(runs, lambda s: (s.get("step_power") or 0.0, step_label(s)))
    steps = sorted(by_step)
    settings = sorted({sample_label(s) for s, _ in runs},
                      key=lambda t: (not t.startswith("n_k"), len(t), t))
    color = {t: COLORS[i % len(COLORS)] for i, t in enumerate(settings)}
    problem = runs[0][0].get("problem", "").split(" nodes=")[0]

    # (c): errors against Delta_k, n_k, value gap.
    fig, axes = plt.subplots(3, len(steps), figsize=(5.2 * len(steps), 10), squeeze=False)
    for j, sk in enumerate(steps):
        per = group(by_step[sk], sample_label)
        ax = axes[0][j]
        setting_bands(ax, per, settings, color,
                      (("q_linf_error", "-", ": sup over all actions"),
                       ("q_linf_error_pi_k", "--", ": sup_s sum_a pi_k |.|")))
        any_run = by_step[sk][0][1]
        ax.plot(any_run["iteration"], any_run["step_size"], "k-", lw=2, label="Delta_k")
        finish_axes(ax, f"{sk[1]}: ||Q^pi_k - Q_hat_k||_inf vs Delta_k", **K_AXES)
        for row, column, title in ((1, "samples", "n_k"), (2, "value_gap", "E_nu[V* - V^pi_k]")):
            setting_bands(axes[row][j], per, settings, color, ((column, "-", ""),))
            finish_axes(axes[row][j], f"{sk[1]}: {title}", **K_AXES)
    axes[0][0].legend(fontsize=6.5)
    axes[1][0].legend(fontsize=7)
    seeds = len({s.get("params", {}).get("seed") for s, _ in runs})
    fig.suptitle(f"{name}: {problem[:90]}\nmedian over {seeds} seeds, band min-max", fontsize=9)
    save_figure(fig, os.path.join(out_dir, "sample_rule.png"), dpi=110)

    # (b): the norms along k.
    fig, axes = plt.subplots(1, len(steps), figsize=(5.2 * len(steps), 4.2), squeeze=False)
    for j, sk in enumerate(steps):
        ax = axes[0][j]
        setting_bands(ax, group(by_step[sk], sample_label), settings, color,
                      (("policy_rkhs_norm", "-", ": ||f_(k+1)||_H"),
                       ("q_rkhs_norm", "--", ": ||Q_hat_k||_H"),
                       ("q_true_rkhs_norm_lb", ":", ": ||Q^pi_k||_H lower bound")))
        finish_axes(ax, f"{sk[1]}", **K_AXES)
    axes[0][0].legend(fontsize=6.5)
    fig.suptitle(f"{name}: RKHS norms along k (median over {seeds} seeds, band min-max)",
                 fontsize=9)
    save_figure(fig, os.path.join(out_dir, "norms.png"), dpi=110)

    lines = ["| schedule | n_k | seeds | k with err <= Delta_k: all actions / pi_k-weighted / "
             "optimal action (of K, mean) | final err: all / pi_k / optimal (median) | "
             "final Delta_K | total samples (median) | final E[V* - V^pi_K] (median) | "
             "sum 2 Delta_k err_k / sum Delta_k (median) | final ||f||_H, ||Q_hat||_H, "
             "||Q^pi||_H >= (median) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for sk in steps:
        per = group(by_step[sk], sample_label)
        for t in settings:
            if t not in per:
                continue
            rs = per[t]
            cnt = [np.mean([np.sum(c[m] <= c["step_size"]) for _, c in rs])
                   for m in ("q_linf_error", "q_linf_error_pi_k", "q_linf_error_greedy")]
            fin = [np.median([c[m][-1] for _, c in rs])
                   for m in ("q_linf_error", "q_linf_error_pi_k", "q_linf_error_greedy")]
            k_total = len(rs[0][1]["iteration"])
            err_term = np.median([np.sum(2 * c["step_size"] * c["q_linf_error_pi_k"]) /
                                  np.sum(c["step_size"]) for _, c in rs])
            lines.append(
                f"| {sk[1]} | {t} | {len(rs)} | {cnt[0]:.1f} / {cnt[1]:.1f} / {cnt[2]:.1f} "
                f"(of {k_total}) | {fin[0]:.3f} / {fin[1]:.3f} / {fin[2]:.3f} | "
                f"{rs[0][1]['step_size'][-1]:.3f} | "
                f"{np.median([s['total_samples'] for s, _ in rs]):.0f} | "
                f"{np.median([c['value_gap'][-1] for _, c in rs]):.4f} | {err_term:.3f} "
                f"(pi_k-weighted) | {np.median([c['policy_rkhs_norm'][-1] for _, c in rs]):.1f}, "
                f"{np.median([c['q_rkhs_norm'][-1] for _, c in rs]):.1f}, "
                f"{np.median([c['q_true_rkhs_norm_lb'][-1] for _, c in rs]):.1f} |")
    write_lines(os.path.join(out_dir, "sample_rule.md"), lines)
    return True


def plot_ppo_norms(groups, name, out_dir, plt, label_of):
    """RKHS-PPO runs: ||f_k||_H and ||Q_hat_k||_H along k, one panel per setting."""
    keys = sorted(groups)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    lines = ["| setting | seeds | policy norm exact | ||f_K||_H (median, min-max) | "
             "sum_k Delta_k ||Q_hat_k||_H (median) | ||Q_hat_k||_H, k = 1 / K (median) |",
             "|---|---|---|---|---|---|"]
    for i, key in enumerate(keys):
        runs = groups[key]
        col = COLORS[i % len(COLORS)]
        x = runs[0][1]["iteration"]
        n = min(len(c["iteration"]) for _, c in runs)
        x = x[:n]
        f = [c["policy_rkhs_norm"][:n] for _, c in runs]
        median_band(axes[0], x, f, col, "-", f"{label_of(key)}: ||f_k+1||_H")
        median_band(axes[0], x, [c["policy_rkhs_norm_bound"][:n] for _, c in runs], col, ":",
                    f"{label_of(key)}: sum Delta_j ||Q_hat_j||")
        median_band(axes[1], x, [c["q_rkhs_norm"][:n] for _, c in runs], col, "-",
                    f"{label_of(key)}: ||Q_hat_k||_H")
        exact = all(np.all(c.get("policy_rkhs_norm_exact", np.array([0.0])) == 1.0)
                    for _, c in runs)
        lines.append(
            f"| {label_of(key)} | {len(runs)} | {'yes' if exact else 'no'} | "
            f"{np.median([v[-1] for v in f]):.1f} ({np.min([v[-1] for v in f]):.1f}-"
            f"{np.max([v[-1] for v in f]):.1f}) | "
            f"{np.median([c['policy_rkhs_norm_bound'][n - 1] for _, c in runs]):.1f} | "
            f"{np.median([c['q_rkhs_norm'][0] for _, c in runs]):.1f} / "
            f"{np.median([c['q_rkhs_norm'][n - 1] for _, c in runs]):.1f} |")
    for ax, title in zip(axes, ["policy: ||f_(k+1)||_H (solid), triangle bound (dotted)",
                                "||Q_hat_k||_H"]):
        finish_axes(ax, title, legend=6.5, **K_AXES)
    fig.suptitle(f"{name}: RKHS norms along k (median over seeds, band min-max)", fontsize=9)
    save_figure(fig, os.path.join(out_dir, "rkhs_norms.png"), dpi=110)
    write_lines(os.path.join(out_dir, "norms.md"), lines)


def main():
    if len(sys.argv) != 2 or not os.path.isdir(sys.argv[1]):
        sys.exit(__doc__)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if not is_chain_mirror_descent(sys.argv[1]):
        sys.exit(f"open_problems: {sys.argv[1]}: not a chain-mirror-descent experiment "
                 "(RKHS-PPO folders: use `rkhs plot`)")
    if not plot_chain(sys.argv[1], plt):
        sys.exit(1)


if __name__ == "__main__":
    main()
