"""Helpers the plot scripts share (plot_results.py, plot_search.py, open_problems.py,
sample_complexity.py import it from this folder): the plots/ folder, an axes' finishing, a
figure's saving, a median band over seeds, a Markdown table's writing (to a file, or printed and
with --table written), a metrics.csv's reading, the LABEL=EXPERIMENT_DIR[:param=value,...]
arguments of the comparison scripts.
Nothing here picks a backend: the callers set Agg before they import matplotlib.pyplot.
"""
import csv
import json
import math
import os
import sys

import numpy as np


def plots_dir(exp_dir):
    """exp_dir/plots, made if missing."""
    out_dir = os.path.join(exp_dir, "plots")
    os.makedirs(out_dir, exist_ok=True)
    return out_dir


def finish_axes(ax, title=None, xlabel=None, ylabel=None, xscale=None, yscale=None,
                fontsize=None, which="major", legend=None):
    """Scales, labels, title (at `fontsize` if given), a grid (alpha 0.3, `which` ticks) and,
    with legend = a font size, the legend."""
    if xscale is not None:
        ax.set_xscale(xscale)
    if yscale is not None:
        ax.set_yscale(yscale)
    if xlabel is not None:
        ax.set_xlabel(xlabel)
    if ylabel is not None:
        ax.set_ylabel(ylabel)
    if title is not None:
        ax.set_title(title, **({} if fontsize is None else {"fontsize": fontsize}))
    ax.grid(True, which=which, alpha=0.3)
    if legend is not None:
        ax.legend(fontsize=legend)


def save_figure(fig, path, dpi=110, announce=True, **layout):
    """tight_layout(**layout), the PNG at `path`, the figure closed; prints the path if announce."""
    import matplotlib.pyplot as plt

    fig.tight_layout(**layout)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    if announce:
        print(path)
    return path


def write_lines(path, lines):
    """The lines, one a line, to `path` (UTF-8), and the path printed."""
    with open(path, "w", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
    print(path)


def print_table(lines, path=None):
    """A Markdown table's lines, printed, and with `path` also written there (UTF-8; the
    comparison scripts' --table)."""
    table = "\n".join(lines)
    print(table)
    if path:
        with open(path, "w", encoding="utf-8") as f:
            f.write(table + "\n")


def median_band(ax, x, ys, color, style, label, alpha=0.12):
    """The median over the rows of ys (NaN ignored), a band from their min to their max."""
    y = np.vstack(ys)
    ax.plot(x, np.nanmedian(y, axis=0), style, color=color, label=label, lw=1.4)
    ax.fill_between(x, np.nanmin(y, axis=0), np.nanmax(y, axis=0), color=color, alpha=alpha)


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


def parse_folder_arg(text, tool, label_optional=False):
    """(label, path, wanted params) of a LABEL=EXPERIMENT_DIR[:param=value,...] argument
    (compare_methods.py, solved_table.py, cost_per_iteration.py); with label_optional a bare
    folder is its own label. Exits naming the tool on a malformed argument or a missing folder."""
    label, sep, rest = text.partition("=")
    if not sep:
        if not label_optional:
            sys.exit(f"{tool}: '{text}': expected LABEL=EXPERIMENT_DIR[:param=value,...]")
        label, rest = os.path.basename(os.path.normpath(text)), text
    path, _, filters = rest.partition(":")
    wanted = {}
    for item in filter(None, filters.split(",")):
        if "=" not in item:
            sys.exit(f"{tool}: filter '{item}': expected param=value")
        k, v = item.split("=", 1)
        wanted[k] = v
    if not os.path.isdir(path):
        sys.exit(f"{tool}: '{path}': no such experiment folder")
    return label, path, wanted


def params_match(summary, wanted):
    """True when summary.json's params have every wanted value (compared as text)."""
    params = summary.get("params", {})
    return all(str(params.get(k)) == v for k, v in wanted.items())
