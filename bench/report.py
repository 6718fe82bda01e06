#!/usr/bin/python3
"""Turns bench_suite's Google Benchmark JSON into a Markdown table and a log-log plot.

  ./build/bench/bench_suite --benchmark_out=suite.json --benchmark_out_format=json
  /usr/bin/python3 bench/report.py suite.json [more.json ...] \
      --markdown docs/perf/table.md --plot docs/figures/perf_solvers.png

Table columns: operation, n, threads, time, GFLOP/s, % of peak (of the bound named in the row's
label: DGEMM for flop-bound rows, the STREAM triad for bandwidth-bound ones; both measured by the
same process before its rows ran), kernel evaluations/s, GB/s, peak resident memory (the row's
high-water mark; "+" the part it added over what was resident when it started).
Several JSON files may be given (e.g. the main run and a separate run of the Scale/ rows); their
rows are concatenated, each file's peaks heading its own section.
The plot: time against n per solver (Solve/ and Scale/ rows), log-log, one line per solver.
Uses only the standard library and Debian's matplotlib (python3-matplotlib).
"""
import argparse
import json
import math
import os
import sys


def parse_name(name):
    """'Solve/DenseLU/n:4000/threads:2' -> ('Solve', 'DenseLU', {'n': '4000', 'threads': '2'})."""
    parts = name.split("/")
    family = parts[0]
    op = []
    params = {}
    for p in parts[1:]:
        if p in ("real_time", "process_time", "manual_time"):
            continue  # Google Benchmark's timing suffixes
        if ":" in p:
            k, v = p.split(":", 1)
            params[k] = v
        else:
            op.append(p)
    return family, "/".join(op), params


def seconds(row):
    scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[row.get("time_unit", "ns")]
    return row["real_time"] * scale


def fmt_time(s):
    if s >= 1.0:
        return f"{s:.2f} s"
    if s >= 1e-3:
        return f"{s * 1e3:.1f} ms"
    return f"{s * 1e6:.0f} us"


def fmt_num(v, digits=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if v == 0:
        return "0"
    if abs(v) >= 1e6 or abs(v) < 1e-2:
        return f"{v:.2e}"
    return f"{v:.{digits}g}"


def fmt_evals(v):
    if v is None:
        return ""
    return f"{v:.2e}"


def load(paths):
    runs = []
    for path in paths:
        with open(path) as f:
            runs.append((path, json.load(f)))
    return runs


def table(runs):
    out = []
    for path, doc in runs:
        ctx = doc.get("context", {})
        out.append(
            f"Source `{os.path.basename(path)}` ({ctx.get('linear_algebra', '?')}; "
            f"{ctx.get('num_cpus', '?')} CPUs; load average at start "
            f"{ctx.get('loadavg_at_start', '?')}). Peaks measured in the same process: DGEMM "
            f"(n = 4000) {float(ctx.get('peak_dgemm_gflops_1t', 'nan')):.1f} GFLOP/s on 1 "
            f"thread, {float(ctx.get('peak_dgemm_gflops_2t', 'nan')):.1f} on 2; triad "
            f"{float(ctx.get('peak_triad_gbs_1t', 'nan')):.1f} GB/s on 1 thread, "
            f"{float(ctx.get('peak_triad_gbs_2t', 'nan')):.1f} on 2.")
        out.append("")
        out.append("| operation | n | threads | time | GFLOP/s | % of peak (bound) | "
                   "kernel evals/s | GB/s | memory (peak RSS, +added) | notes |")
        out.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        for row in doc.get("benchmarks", []):
            if row.get("run_type") == "aggregate":
                continue
            family, op, params = parse_name(row["name"])
            threads = params.pop("threads", "")
            n = params.pop("n", "")
            opname = f"{family}/{op}"
            if params:
                opname += " (" + ", ".join(f"{k}={v}" for k, v in params.items()) + ")"
            if row.get("error_occurred"):
                out.append(f"| {opname} | {n} | {threads} | error | | | | | | "
                           f"{row.get('error_message', '')} |")
                continue
            label = row.get("label", "")
            bound = ""
            notes = []
            if label.startswith("bound="):
                bound = label.split()[0].split("=", 1)[1]
                rest = label[len(label.split()[0]):].strip()
                if rest:
                    notes.append(rest)
            elif label:
                notes.append(label)
            pct = row.get("pct_peak")
            pct_s = f"{pct:.0f}% ({bound})" if pct is not None else ""
            for key, name in (("iterations", "iters"), ("rel_residual", "res"),
                              ("nonzeros", "nnz"), ("centers", "centres")):
                if key in row and key != "iterations":
                    notes.append(f"{name} {fmt_num(row[key])}")
            if "solve_s" in row:
                notes.insert(0, f"assembly {fmt_time(row['assembly_s'])}, solve "
                             f"{fmt_time(row['solve_s'])}, {int(row.get('iterations', 0))} it")
            mem = ""
            if "rss_MiB" in row:
                mem = f"{row['rss_MiB']:.0f} MiB (+{row['added_MiB']:.0f})"
            out.append(
                f"| {opname} | {n} | {threads} | {fmt_time(seconds(row))} | "
                f"{fmt_num(row.get('GFLOP/s'))} | {pct_s} | {fmt_evals(row.get('kernel_evals/s'))} | "
                f"{fmt_num(row.get('GB/s'))} | {mem} | {'; '.join(notes)} |")
        out.append("")
    return "\n".join(out)


def plot(runs, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = {}
    for _, doc in runs:
        blas = "OpenBLAS" in doc.get("context", {}).get("linear_algebra", "")
        for row in doc.get("benchmarks", []):
            if row.get("error_occurred") or row.get("run_type") == "aggregate":
                continue
            family, op, params = parse_name(row["name"])
            if family not in ("Solve", "Scale") or "n" not in params:
                continue
            key = op + (f" (m={params['m']})" if "m" in params else "") + \
                f", {params.get('threads', '?')} thr" + (", OpenBLAS" if blas else "")
            series.setdefault(key, []).append((int(params["n"]), seconds(row)))
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for key in sorted(series):
        pts = sorted(series[key])
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=key)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("n (transitions)")
    ax.set_ylabel("wall time of Fit (s)")
    ax.set_title("Fixed-point KRR: time against n (CartPole-like data, Gaussian/Wendland)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("json", nargs="+", help="Google Benchmark JSON file(s) of bench_suite")
    ap.add_argument("--markdown", help="write the table here (default: stdout)")
    ap.add_argument("--plot", help="write the log-log plot (PNG) here")
    args = ap.parse_args()
    runs = load(args.json)
    md = table(runs)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(md + "\n")
    else:
        sys.stdout.write(md + "\n")
    if args.plot:
        plot(runs, args.plot)


if __name__ == "__main__":
    main()
