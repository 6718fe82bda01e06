"""Plots of rkhs::search's kinds, called by plot_results.py (read only from the CSVs):

  reps / more on functions (a `distance` column): distance.png, |mu - x*| against objective
      evaluations on a log scale, one panel per objective, the median over seeds per setting
  improvement-bounds (a `cpo` column): bounds.png, each bound against the true improvement over
      all pairs (the bounds lie below the diagonal), and tightness.png, bound / true improvement
      against E_{d'} KL(pi || pi') for the pairs that improve, and cpi_guarantee.png, the
      true improvement of CPI's conservative step toward each pair's new policy against its
      guarantee (Kakade & Langford 2002)
  implicit-trust-vi (a `policy_gap` column): vi.png, the Theorem 1 gap between the two forms, the
      distance to Corollary 2's limit, the soft suboptimality against Theorem 2's bound, the
      true return
"""
import os

import numpy as np

from plot_common import finish_axes, save_figure


def _label(setting, drop=()):
    items = [(k, v) for k, v in setting if k not in drop]
    return ", ".join(f"{k}={v}" for k, v in items) if items else "all runs"


def _median_curve(members, x_key, y_key):
    n = min(len(c[y_key]) for _, c in members)
    ys = np.vstack([np.pad(c[y_key], (0, 0))[:n] for _, c in members])
    xs = np.vstack([c[x_key][:n] for _, c in members])
    return np.median(xs, axis=0), np.median(ys, axis=0)


def plot_distance(plt, groups, name, path):
    objectives = sorted({dict(s).get("objective_name", "objective") for s in groups})
    fig, axes = plt.subplots(1, len(objectives), figsize=(6.5 * len(objectives), 4.5), squeeze=False)
    for ax, objective in zip(axes[0], objectives):
        k = 0
        for setting, members in sorted(groups.items(), key=lambda g: str(g[0])):
            if dict(setting).get("objective_name", "objective") != objective:
                continue
            color = f"C{k % 10}"
            k += 1
            for _, c in members:
                ax.plot(c["evaluations"], np.maximum(c["distance"], 1e-12), color=color, alpha=0.25,
                        linewidth=0.8)
            reached = sum(1 for s, c in members if s.get("iterations_to_target") is not None)
            ax.plot([], [], color=color, linewidth=2,
                    label=f"{_label(setting, ('objective_name',))} ({reached}/{len(members)} reached)")
        finish_axes(ax, f"{name}: {objective}", "objective evaluations", "|mu - x*|", "log", "log",
                    which="both", legend=8)
    save_figure(fig, path, dpi=120)


def plot_env_returns(plt, groups, name, path):
    """R(mu) on the evaluation episodes against training env steps, one panel per setting."""
    settings = sorted(groups.items(), key=lambda g: str(g[0]))
    fig, axes = plt.subplots(1, len(settings), figsize=(6.5 * len(settings), 4.5), squeeze=False)
    for ax, (setting, members) in zip(axes[0], settings):
        for _, c in members:
            ax.plot(c["env_steps"], c["eval_return"], color="C0", alpha=0.35, linewidth=0.9)
        x, y = _median_curve(members, "env_steps", "eval_return")
        ax.plot(x, y, color="C3", linewidth=2, label=f"median over {len(members)} seeds")
        threshold = members[0][0].get("target_return")
        if threshold is not None:
            ax.axhline(threshold, color="black", linewidth=1, linestyle="--", label="threshold")
        finish_axes(ax, f"{name}: {_label(setting)}", "training env steps (log)",
                    "return of the mean policy (10 evaluation episodes)", xscale="log", legend=8)
    save_figure(fig, path, dpi=120)


BOUNDS = [("cpi", "CPI"), ("uspi", "USPI"), ("trpo", "TRPO"), ("cpo", "CPO")]


def plot_bounds(plt, groups, name, out_dir):
    settings = sorted(groups.items(), key=lambda g: str(g[0]))
    fig, axes = plt.subplots(1, len(settings), figsize=(6 * len(settings), 5), squeeze=False)
    for ax, (setting, members) in zip(axes[0], settings):
        true = np.concatenate([c["true_improvement"] for _, c in members])
        lo, hi = true.min(), true.max()
        for k, (key, label) in enumerate(BOUNDS):
            b = np.concatenate([c[key] for _, c in members])
            ax.scatter(true, b, s=6, color=f"C{k}", alpha=0.6, label=label)
        ax.scatter(true, np.concatenate([c["surrogate"] for _, c in members]), s=4, color="gray",
                   alpha=0.5, label="surrogate L")
        diag = np.linspace(lo, hi, 400)  # y = x is curved on the symlog axis: many points
        ax.plot(diag, diag, color="black", linewidth=1, label="bound = true")
        ax.set_yscale("symlog", linthresh=0.1)
        finish_axes(ax, f"{name}: {_label(setting)}", "true improvement J(pi) - J(pi')",
                    "lower bound (symlog)", legend=8)
    save_figure(fig, os.path.join(out_dir, "bounds.png"), dpi=120)

    fig, axes = plt.subplots(1, len(settings), figsize=(6 * len(settings), 5), squeeze=False)
    for ax, (setting, members) in zip(axes[0], settings):
        true = np.concatenate([c["true_improvement"] for _, c in members])
        kl = np.concatenate([c["mean_kl"] for _, c in members])
        up = true > 1e-9
        for k, (key, label) in enumerate(BOUNDS + [("surrogate", "surrogate L")]):
            b = np.concatenate([c[key] for _, c in members])
            ratio = np.clip(b[up] / true[up], -100.0, 2.0)
            ax.scatter(kl[up], ratio, s=6, color=f"C{k}" if key != "surrogate" else "gray",
                       alpha=0.6, label=label)
        ax.axhline(1.0, color="black", linewidth=1)
        ax.axhline(0.0, color="black", linewidth=0.5, linestyle="--")
        ax.set_yscale("symlog", linthresh=1.0)
        finish_axes(ax, f"tightness, {_label(setting)} ({int(up.sum())} improving pairs)",
                    "E_{s~d'} KL(pi || pi')(s)", "bound / true improvement (clipped to [-100, 2])",
                    xscale="log", which="both", legend=8)
    save_figure(fig, os.path.join(out_dir, "tightness.png"), dpi=120)

    if "cpi_guarantee" in members[0][1]:
        plot_cpi_guarantee(plt, settings, os.path.join(out_dir, "cpi_guarantee.png"))


def plot_cpi_guarantee(plt, settings, path):
    """CPI's guarantee against the true improvement of its conservative step, for the pairs
    whose policy advantage is positive (the step is taken), log-log: the points lie above the
    diagonal when the guarantee holds."""
    fig, axes = plt.subplots(1, len(settings), figsize=(6 * len(settings), 5), squeeze=False)
    for ax, (setting, members) in zip(axes[0], settings):
        guarantee = np.concatenate([c["cpi_guarantee"] for _, c in members])
        improvement = np.concatenate([c["cpi_step_improvement"] for _, c in members])
        stepped = np.concatenate([c["cpi_step_alpha"] for _, c in members]) > 0
        g, t = guarantee[stepped], improvement[stepped]
        ax.scatter(g, t, s=6, color="C0", alpha=0.6, label=f"{int(stepped.sum())} CPI steps")
        if g.size:
            lo, hi = min(g.min(), t.min()), max(g.max(), t.max())
            ax.plot([lo, hi], [lo, hi], color="black", linewidth=1, label="improvement = guarantee")
        finish_axes(ax, f"CPI guarantee, {_label(setting)}", "guarantee AA^2 / (8 R (1 - gamma))",
                    "true improvement of the CPI step J(pi_alpha) - J(pi')", xscale="log",
                    yscale="log", legend=8)
    save_figure(fig, path, dpi=120)


def plot_vi(plt, groups, name, path):
    """One row of three panels per data_transitions value (all runs in one row without it)."""
    rows = sorted({dict(s).get("data_transitions", "") for s in groups}, key=str)
    fig, axes = plt.subplots(len(rows), 3, figsize=(19, 4.8 * len(rows)), squeeze=False)
    for row, data in zip(axes, rows):
        members_of = [(s, m) for s, m in sorted(groups.items(), key=lambda g: str(g[0]))
                      if dict(s).get("data_transitions", "") == data]
        for k, (setting, members) in enumerate(members_of):
            color = f"C{k % 10}"
            label = _label(setting, ("data_transitions",))
            x, gap = _median_curve(members, "iteration", "policy_gap")
            _, lim = _median_curve(members, "iteration", "limit_gap")
            row[0].plot(x, np.maximum(lim, 1e-17), color=color, label=label)
            row[0].plot(x, np.maximum(gap, 1e-17), color=color, linestyle=":", linewidth=1)
            _, soft = _median_curve(members, "iteration", "soft_gap")
            _, bound = _median_curve(members, "iteration", "theorem2_bound")
            row[1].plot(x, np.maximum(soft, 1e-17), color=color, label=label)
            row[1].plot(x, bound, color=color, linestyle="--", linewidth=1)
            _, ret = _median_curve(members, "iteration", "true_return")
            row[2].plot(x, ret, color=color, label=label)
        b = members_of[0][1][0][0]
        row[2].axhline(b.get("optimal_return", np.nan), color="black", linewidth=1, label="optimal")
        row[2].axhline(b.get("behaviour_return", np.nan), color="gray", linewidth=1,
                       label="behaviour")
        where = f"data_transitions={data}" if data != "" else ""
        row[0].set_yscale("log")
        row[0].set_title(f"{where} max|pi_k - pi*_lambda| (solid), BRAC vs trust form (dotted)",
                         fontsize=9)
        row[1].set_yscale("log")
        row[1].set_ylim(1e-16, 1e3)
        row[1].set_title(f"{where} V*_lambda - V^pi_k_lambda (solid), Theorem 2 bound (dashed)",
                         fontsize=9)
        row[2].set_title(f"{where} true return J(pi_k) (median over seeds)", fontsize=9)
        for ax in row:
            finish_axes(ax, xlabel="iteration k", which="both")
        row[2].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.suptitle(name)
    save_figure(fig, path, dpi=110)


def plot(plt, groups, runs, name, out_dir, kind):
    """Draws the figures of a search kind (reps, more, improvement-bounds, implicit-trust-vi);
    False if the runs hold nothing to draw."""
    columns = runs[0][1]
    if kind == "improvement-bounds":
        plot_bounds(plt, groups, name, out_dir)
        return True
    if kind == "implicit-trust-vi":
        plot_vi(plt, groups, name, os.path.join(out_dir, "vi.png"))
        return True
    # reps / more: distance to the optimum on the synthetic objectives, returns on an [env].
    if "distance" in columns and not np.all(np.isnan(columns["distance"])):
        plot_distance(plt, groups, name, os.path.join(out_dir, "distance.png"))
        return True
    if "evaluations" in columns and "eval_return" in columns:
        plot_env_returns(plt, groups, name, os.path.join(out_dir, "returns.png"))
        return True
    return False
