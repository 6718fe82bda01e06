#!/usr/bin/env python3
"""Plots of an rkhs experiment folder, read only from its CSVs and summary.json files.

    plot_results.py RESULTS_DIR [--x iteration|env_steps] [--window 5]

RESULTS_DIR is results/<experiment> (or results/, to plot every experiment in it). Writes
RESULTS_DIR/plots/learning_curves.png (mean +- std over seeds of each iteration's return, raw and
moving average, one curve per setting; the band is clipped to the range the returns take, the
environment's threshold is drawn, legends read Delta_k = c k^-p for step-size sweeps, the title
names the environment, backend and c), eval_curves.png when eval_return is recorded (lines
through the evaluated iterations only); with --x env_steps the files are learning_curves_env_steps.png
and eval_curves_env_steps.png, so both views can sit side by side; and
heatmap_final_return.png / heatmap_steps_to_threshold.png when exactly two parameters besides
the seed are swept (e.g. schedule_c x schedule_power). Runs evaluated with 100 episodes or more
(summary.json's eval_episodes) also get solved_curves.png and solved.md, Gymnasium's "solved"
view: the evaluation mean return (sampled actions; the greedy policy dashed when
eval_greedy_return is recorded) against TRAINING env steps with the threshold line, the per-batch
training mean beside it, labelled as such, and per setting the seeds solved, the median
steps_to_solved and the seeds that stay solved (every later evaluation >= threshold). Inverse-RL runs (kind irl-tabular, a
`gap` column) get gap.png instead: G(theta_i) - G* per iteration on a log scale, one thin line per
run and the median per setting. Sample-complexity runs get sample_complexity.py's figures and
slope table (error against n, L2 and L-infinity panels, bootstrap intervals); chain-mirror-descent
runs get open_problems.py's figures (sample_rule.png, norms.png, sample_rule.md), and RKHS-PPO runs
that record q_rkhs_norm also get rkhs_norms.png and norms.md (||f_k||_H, ||Q_hat_k||_H along k).
"""
import argparse
import tomllib
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plot_search  # noqa: E402
from plot_common import (BrokenRun, excerpt, finish_axes, params_match,  # noqa: E402
                         parse_folder_arg, plots_dir, read_metrics, read_summary, save_figure,
                         write_lines)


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
                    and "gap" not in columns and "cpo" not in columns
                    and "true_return" not in columns):
                raise BrokenRun(f"{metrics_path}: missing column mean_return")
        except BrokenRun as e:
            broken.append(str(e))
            continue
        runs.append((summary, columns))
    return runs, broken, incomplete


def read_labeled_runs(text, tool, columns=()):
    """(label, runs) of a LABEL=EXPERIMENT_DIR[:param=value,...] argument (compare_methods.py,
    cost_per_iteration.py, span_coverage.py): the complete runs whose summary.json params match
    and whose metrics.csv has every column in `columns`; broken runs are listed on stderr; exits
    in one line naming the tool when no run is left."""
    label, path, wanted = parse_folder_arg(text, tool)
    runs, broken, _ = read_runs(path)
    for b in broken:
        print(f"{tool}: broken run excluded: {b}", file=sys.stderr)
    keep = [(s, c) for s, c in runs if params_match(s, wanted) and all(k in c for k in columns)]
    if not keep:
        need = f" with the column(s) {', '.join(columns)}" if columns else ""
        sys.exit(f"{tool}: '{text}': no complete run matches{need}")
    return label, keep


def setting_of(summary):
    params = {k: v for k, v in summary.get("params", {}).items() if k != "seed"}
    return tuple(sorted(params.items()))


def irl_setting_of(summary, exp_dir):
    """setting_of for irl-continuous runs, naming AIRL's reward form (irl.airl_reward from the
    run's config.toml) on airl and vairl runs whose sweep does not set it, so that a folder
    holding both forms labels each (log-ratio, shaping)."""
    setting = setting_of(summary)
    if summary.get("update") in ("airl", "vairl") and "irl_airl_reward" not in dict(setting):
        form = run_config(summary, exp_dir).get("irl", {}).get("airl_reward")
        if form:
            setting = tuple(sorted(setting + (("irl_airl_reward", form),)))
    return setting


def sort_key(setting):
    """Settings in numeric order of their values (strings after numbers)."""
    return tuple((0, float(v), "") if isinstance(v, (int, float)) else (1, 0.0, str(v))
                 for _, v in setting)


def fmt_number(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


def label_of(setting, step_scale=None):
    """A legend entry. A swept step-size exponent reads Delta_k = c k^-p (c from the sweep, or
    the common config value step_scale); other parameters read key=value."""
    if not setting:
        return "all runs"
    params = dict(setting)
    parts = []
    if "schedule_power" in params:
        c = params.pop("schedule_c", step_scale)
        c_text = "" if c is None else f"{fmt_number(c)}·"
        parts.append(f"Δ_k = {c_text}k^-{fmt_number(params.pop('schedule_power'))}")
    parts += [f"{k}={fmt_number(v)}" for k, v in sorted(params.items())]
    return ", ".join(parts)


def run_config(summary, exp_dir):
    """The run's resolved config.toml as a dict ({} when it cannot be read)."""
    path = os.path.join(exp_dir, summary.get("run_id", ""), "config.toml")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError):
        return {}


def describe(runs, exp_dir):
    """(title suffix naming env, backend and c, the common step scale c or None, threshold)."""
    envs = sorted({str(s.get("env")) for s, _ in runs if s.get("env")})
    backends = sorted({str(s.get("backend")) for s, _ in runs if s.get("backend")})
    scales = set()
    for s, _ in runs:
        cfg = run_config(s, exp_dir)
        c = cfg.get("schedule", {}).get("c")
        rule = cfg.get("schedule", {}).get("rule")
        if c is not None and rule in (None, "power", "constant"):
            scales.add(c)
    scale = scales.pop() if len(scales) == 1 else None
    parts = []
    if envs:
        parts.append("/".join(envs) + (f" ({'/'.join(backends)})" if backends else ""))
    if scale is not None:
        parts.append(f"c = {fmt_number(scale)}")
    thresholds = {s.get("threshold") for s, _ in runs if s.get("threshold") is not None}
    threshold = thresholds.pop() if len(thresholds) == 1 else None
    return ", ".join(parts), scale, threshold


def moving_average(y, window):
    """The mean of the last `window` recorded values at each recorded point (NaN rows, e.g. the
    iterations without an evaluation, stay NaN and do not count towards the window)."""
    out = np.full_like(y, np.nan)
    idx = np.flatnonzero(~np.isnan(y))
    vals = y[idx]
    for j, i in enumerate(idx):
        out[i] = vals[max(0, j - window + 1): j + 1].mean()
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


def plot_curves(groups, key, x_key, window, title, path, ylabel, step_scale=None, threshold=None):
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    # The band is clipped to the range the returns take (a return cannot exceed CartPole's 500
    # nor Acrobot's 0, but mean + std can).
    values = np.concatenate([c[key] for runs in groups.values() for _, c in runs if key in c])
    values = values[np.isfinite(values)]
    lo, hi = (values.min(), values.max()) if len(values) else (-np.inf, np.inf)
    for k, (setting, runs) in enumerate(sorted(groups.items(), key=lambda g: sort_key(g[0]))):
        if not all(key in c for _, c in runs):
            continue
        x, mean, std = stack(runs, key, x_key)
        smooth_runs = [(s, {**c, key: moving_average(c[key], window)}) for s, c in runs]
        _, smean, sstd = stack(smooth_runs, key, x_key)
        label = f"{label_of(setting, step_scale)} (n={len(runs)})"
        color = f"C{k % 10}"
        # Only the points that exist (evaluation rows are NaN between evaluations): lines
        # through them, not slivers between NaNs.
        ok = np.isfinite(mean)
        axes[0].plot(x[ok], mean[ok], label=label, lw=1.2, color=color,
                     marker="o" if ok.sum() < 30 else None, ms=3)
        axes[0].fill_between(x[ok], np.clip(mean[ok] - std[ok], lo, hi),
                             np.clip(mean[ok] + std[ok], lo, hi), alpha=0.2, color=color)
        sok = np.isfinite(smean)
        axes[1].plot(x[sok], smean[sok], label=label, lw=1.6, color=color)
        axes[1].fill_between(x[sok], np.clip(smean[sok] - sstd[sok], lo, hi),
                             np.clip(smean[sok] + sstd[sok], lo, hi), alpha=0.2, color=color)
    axes[0].set_title(f"{title}: raw (mean ± std over seeds)", fontsize=10)
    axes[1].set_title(f"{title}: moving average (window {window})", fontsize=10)
    for ax in axes:
        if threshold is not None:
            ax.axhline(threshold, color="k", ls="--", lw=1, alpha=0.7)
            ax.annotate(f"threshold {fmt_number(threshold)}", xy=(0.01, threshold),
                        xycoords=("axes fraction", "data"), fontsize=8, va="bottom")
        ax.set_xlabel(x_key.replace("_", " "))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(ylabel)
    axes[1].legend(fontsize=8, loc="best")
    save_figure(fig, path, dpi=110)


def solved_counts(runs):
    """(runs the criterion applies to, solved, stayed, steps_to_solved of the solved runs) from
    the summaries: the criterion applies when stays_solved is a boolean (not null)."""
    judged = [s for s, _ in runs if isinstance(s.get("stays_solved"), bool)]
    steps = [s["steps_to_solved"] for s in judged if s.get("steps_to_solved") is not None]
    return len(judged), len(steps), sum(bool(s["stays_solved"]) for s in judged), steps


def plot_solved(groups, title, out_dir, step_scale=None, threshold=None):
    """solved_curves.png (evaluation mean return and per-batch training mean against training
    env steps, mean +- std over seeds) and solved.md (per setting: solved, median
    steps_to_solved, stays solved). Only for runs with eval_episodes >= 100."""
    episodes = sorted({s.get("eval_episodes") for runs in groups.values() for s, _ in runs
                       if s.get("eval_episodes")})
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=True)
    lines = ["| setting | seeds | solved | median training env steps to solved | stays solved |",
             "|---|---:|---:|---:|---:|"]
    for k, (setting, runs) in enumerate(sorted(groups.items(), key=lambda g: sort_key(g[0]))):
        color = f"C{k % 10}"
        judged, solved, stayed, steps = solved_counts(runs)
        counts = f"solved {solved}/{judged}, stay {stayed}/{judged}" if judged else "criterion n/a"
        label = f"{label_of(setting, step_scale)} (n={len(runs)}; {counts})"
        for ax, key, style, what in ((axes[0], "eval_return", "-", label),
                                     (axes[0], "eval_greedy_return", "--", None),
                                     (axes[1], "mean_return", "-", label)):
            if not all(key in c and np.isfinite(c[key]).any() for _, c in runs):
                continue
            x, mean, std = stack(runs, key, "env_steps")
            ok = np.isfinite(mean)
            ax.plot(x[ok], mean[ok], style, color=color, lw=1.4, label=what)
            if style == "-":
                ax.fill_between(x[ok], mean[ok] - std[ok], mean[ok] + std[ok], color=color,
                                alpha=0.15)
        med = f"{np.median(steps):,.0f}" if steps else "-"
        lines.append(f"| {label_of(setting, step_scale)} | {len(runs)} | {solved}/{judged} | "
                     f"{med} | {stayed}/{judged} |")
    n_text = "/".join(str(e) for e in episodes) if episodes else "?"
    axes[0].set_title(f"{title}\nevaluation: mean return of {n_text} episodes, sampled actions "
                      "(dashed: greedy, same episodes)", fontsize=9)
    axes[1].set_title(f"{title}\nper-batch training mean return (episodes that ended in the "
                      "iteration's batch)", fontsize=9)
    for ax in axes:
        if threshold is not None:
            ax.axhline(threshold, color="k", ls=":", lw=1, label=f"threshold {fmt_number(threshold)}")
        finish_axes(ax, xlabel="training env steps (evaluation steps excluded)")
    axes[0].set_ylabel("mean return (mean ± std over seeds)")
    axes[0].legend(fontsize=7, loc="best")
    save_figure(fig, os.path.join(out_dir, "solved_curves.png"), dpi=110)
    write_lines(os.path.join(out_dir, "solved.md"), lines)


def running_mean(y):
    y = np.where(np.isnan(y), 0.0, y)
    return np.cumsum(y) / np.arange(1, len(y) + 1)


def plot_bandit(groups, name, path, step_scale=None):
    """The seed's bandit figure: running average reward and running fraction of optimal-arm
    pulls against the iteration t (one policy update per iteration, m pulls each), mean +- std
    over seeds; settings in numeric order, one colour each, the legend below the panels."""
    rows = (len(groups) + 1) // 2 if len(groups) > 3 else 1
    height = 4.8 + 0.2 * rows
    fig, axes = plt.subplots(1, 2, figsize=(13, height))
    alpha = 0.12 if len(groups) <= 6 else 0.05
    cmap = plt.get_cmap("tab10" if len(groups) <= 10 else "tab20")
    for k, (setting, runs) in enumerate(sorted(groups.items(), key=lambda g: sort_key(g[0]))):
        label = f"{label_of(setting, step_scale)} (n={len(runs)})"
        color = cmap(k % 20)
        for ax, key in zip(axes, ("mean_reward", "optimal_action_fraction")):
            length = min(len(c[key]) for _, c in runs)
            ys = np.array([running_mean(c[key][:length]) for _, c in runs])
            x = np.array(runs[0][1]["iteration"][:length])
            mean, std = ys.mean(axis=0), ys.std(axis=0)
            ax.plot(x, mean, label=label if ax is axes[0] else None, lw=1.5, color=color)
            ax.fill_between(x, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1), alpha=alpha,
                            color=color)
    fig.suptitle(name, fontsize=11)
    axes[0].set_title("average reward up to iteration t (mean ± std over seeds)", fontsize=10)
    axes[1].set_title("fraction of optimal-arm pulls up to iteration t", fontsize=10)
    for ax in axes:
        ax.set_xlabel("iteration t")
        ax.grid(alpha=0.3)
        ax.set_ylim(0, 1.02)
    fig.legend(loc="lower center", ncol=2 if len(groups) > 3 else len(groups), fontsize=8,
               frameon=False)
    save_figure(fig, path, dpi=110, rect=(0, (0.2 * rows + 0.15) / height, 1, 1))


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
        save_figure(fig, os.path.join(out_dir, f"heatmap_{field}.png"), dpi=110)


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
    finish_axes(ax, name, "iteration", "G(theta_i) - G*", yscale="log", which="both", legend=8)
    save_figure(fig, path, dpi=120, announce=False)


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
    save_figure(fig, os.path.join(out_dir, "irl_return.png"), dpi=110)

    keys = [("disc_log_loss", "discriminator log-loss"),
            ("disc_accuracy", "discriminator balanced accuracy"),
            ("kl", "KL(pi_j || pi_{j-1})"), ("reward_rkhs_norm", "reward RKHS norm")]
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2))
    for k, (setting, runs) in enumerate(sorted(groups.items())):
        color = f"C{k % 10}"
        for ax, (key, title) in zip(axes, keys):
            x, mean, std = stack(runs, key, "iteration")
            ax.plot(x, mean, color=color, lw=1.4, label=label_of(setting))
            ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.15)
            ax.set_title(title)
            ax.set_xlabel("IRL iteration")
            ax.grid(alpha=0.3)
    axes[1].axhline(0.5, color="k", ls=":", lw=1)
    axes[2].set_yscale("log")
    axes[0].legend(fontsize=7)
    save_figure(fig, os.path.join(out_dir, "irl_diagnostics.png"), dpi=110)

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
    write_lines(os.path.join(out_dir, "table.md"), lines)


SEARCH_KINDS = ("reps", "more", "improvement-bounds", "implicit-trust-vi")


def recorded_kind(exp_dir):
    """The experiment kind the runs' summary.json records (`kind`); for results written before
    the kind was recorded, the kind a summary flag implies, or None (then guess_kind decides
    from the columns)."""
    for name in sorted(os.listdir(exp_dir)):
        path = os.path.join(exp_dir, name, "summary.json")
        if name.startswith(".") or not os.path.isfile(path):
            continue
        try:
            summary = read_summary(path)
        except BrokenRun:
            continue
        if isinstance(summary.get("kind"), str):
            return summary["kind"]
        if summary.get("sample_complexity"):
            return "sample-complexity"
        if summary.get("chain_mirror_descent"):
            return "chain-mirror-descent"
        return None
    return None


def guess_kind(columns):
    """The kind of a run without a recorded kind, from its metrics.csv columns."""
    if "gap" in columns:
        return "irl-tabular"
    if "true_return" in columns:
        return "irl-continuous"
    if "cpo" in columns:
        return "improvement-bounds"
    if "policy_gap" in columns:
        return "implicit-trust-vi"
    if "evaluations" in columns:
        return "reps"
    return "ppo"


def plot_experiment(exp_dir, x_key, window):
    kind = recorded_kind(exp_dir)
    # Sample-complexity runs (one n each, no per-iteration curves): error against n and slopes.
    if kind == "sample-complexity":
        import sample_complexity
        return sample_complexity.plot_experiment(exp_dir)
    # Mirror descent on the chain with Q^pi_k known: open_problems.py.
    if kind == "chain-mirror-descent":
        import open_problems
        return open_problems.plot_chain(exp_dir, plt)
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
    if kind is None:
        kind = guess_kind(runs[0][1])
    out_dir = plots_dir(exp_dir)
    groups = {}
    for s, c in runs:
        key = irl_setting_of(s, exp_dir) if kind == "irl-continuous" else setting_of(s)
        groups.setdefault(key, []).append((s, c))
    name = runs[0][0].get("experiment", os.path.basename(exp_dir))
    bandit = "optimal_action_fraction" in runs[0][1]
    if kind == "irl-tabular":
        plot_gap(groups, name, os.path.join(out_dir, "gap.png"))
        return True
    if kind == "irl-continuous":
        plot_irl(groups, name, out_dir)
        return True
    if kind in SEARCH_KINDS:
        return plot_search.plot(plt, groups, runs, name, out_dir, kind)
    where, scale, threshold = describe(runs, exp_dir)
    title = f"{name} — {where}" if where else name
    suffix = "" if x_key == "iteration" else f"_{x_key}"
    if bandit:
        plot_bandit(groups, title, os.path.join(out_dir, "learning_curves.png"), scale)
    else:
        plot_curves(groups, "mean_return", x_key, window, title,
                    os.path.join(out_dir, f"learning_curves{suffix}.png"),
                    "per-batch training mean return (episodes that ended in the batch)", scale,
                    threshold)
    if all("eval_return" in c and not np.all(np.isnan(c["eval_return"])) for _, c in runs):
        plot_curves(groups, "eval_return", x_key, window, title + " (evaluation)",
                    os.path.join(out_dir, f"eval_curves{suffix}.png"),
                    "evaluation mean return (sampled actions)", scale, threshold)
        if not bandit and all((s.get("eval_episodes") or 0) >= 100 for s, _ in runs):
            plot_solved(groups, title, out_dir, scale, threshold)
    if len(groups) > 1 and len({k for s, _ in runs for k in s.get("params", {}) if k != "seed"}) >= 1:
        plot_heatmaps(runs, out_dir)
    if all("q_rkhs_norm" in c and "policy_rkhs_norm_bound" in c for _, c in runs):
        import open_problems  # ||f_k||_H and ||Q_hat_k||_H along k
        open_problems.plot_ppo_norms(groups, title, out_dir, plt, label_of)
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
