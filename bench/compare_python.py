#!/usr/bin/python3
"""The same workloads in NumPy/SciPy/scikit-learn (Debian's packages) and in the toolkit, in one
run, with the ratios.

  /usr/bin/python3 bench/compare_python.py --build build-perf [--sizes 4000 8000] [--json out.json]

Workloads (Python side, then C++ side):
  1. Gaussian Gram assembly, n = 8000, d = 5 (standard normal points, length scale 1.5):
     sklearn.metrics.pairwise.rbf_kernel(X)  vs  bench_suite's Gram/gaussian/d:5/actions:1/n:8000
     rows (1 and 2 threads). The two sides draw their own N(0, 1) points of the same shape: the
     cost of both codes does not depend on the values.
  2. The fixed-point system K + lambda n I - gamma C (Gaussian, bandwidth 1 on standardized
     states, lambda 1e-3, gamma 0.99, expected next action) at n = 4000 and 8000 on one
     CartPole-like transitions CSV written by this script: NumPy assembly + scipy.linalg.solve
     vs `rkhs fit-q --solver lu` on the same file (its reported Fit seconds: assembly + LU).
     The coefficients of both are compared (max |beta_py - beta_cpp| / max |beta|).
  3. End to end at n = 4000: read the CSV, assemble, solve. Python: np.loadtxt + 2 +
     scipy.linalg.solve; C++: the wall time of the `rkhs fit-q` process (start, CSV read, Fit,
     exit).
  4. Kernel GD at n = 8000: a NumPy loop of the toolkit's KGD (a 40-step Arnoldi spectrum
     estimate from r with modified Gram-Schmidt, then 100 steps beta += eta (r - A beta),
     eta = 5 / n) on the assembled system vs bench_suite's Solve/KernelGD100/n:8000 row (its
     solve phase: the same 140 products), and vs `rkhs fit-q --solver kgd --max-iter 100`
     (assembly + the same steps) on the CSV against NumPy's assembly + loop.
  5. The bare LU at n = 4000 and 8000: scipy.linalg.lu_factor vs bench_suite's LinAlg/LU rows
     (Eigen's PartialPivLU alone), the floor of every dense solve.
  6. Krylov at the largest size: scipy.sparse.linalg.gmres (restart 50, rtol 1e-6) on the
     NumPy-assembled dense A vs `rkhs fit-q --solver gmres --tol 1e-6`, and the toolkit's own
     GMRES against its own LU (`fit-q --solver lu`) on the same file.
Before anything, threadpoolctl reports which BLAS NumPy loaded; the script refuses to run on
anything but OpenBLAS (Debian's libopenblas0-pthread; the reference BLAS is ~5x slower and no
fair peer) unless --any-blas is given, and prints the library, version, architecture and
threads with every run.
Ratios are Python time / C++ time (> 1: the toolkit is faster). Times are the best of
--repeats runs for the Python side.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.linalg
import scipy.sparse.linalg
from sklearn.metrics.pairwise import rbf_kernel
from threadpoolctl import threadpool_info

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cartpole_like import cartpole_like  # noqa: E402  (shared with mpi_scaling.py)

LAMBDA = 1e-3
GAMMA = 0.99
BANDWIDTH = 1.0


def write_csv(path, s, a, r, ns, done, na, pi):
    cols = np.column_stack([s, a, r, ns, done, na, pi])
    header = "s0,s1,s2,s3,a,r,ns0,ns1,ns2,ns3,done,na,pi0,pi1"
    fmt = ["%.17g"] * 4 + ["%d", "%.17g"] + ["%.17g"] * 4 + ["%d", "%d", "%.17g", "%.17g"]
    np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt=fmt)


def read_csv(path):
    m = np.loadtxt(path, delimiter=",", skiprows=1)
    return (m[:, 0:4], m[:, 4].astype(int), m[:, 5], m[:, 6:10], m[:, 10], m[:, 11].astype(int),
            m[:, 12:14])


def assemble(s, a, r, ns, done, pi):
    """K + lambda n I - gamma C, expected next action, standardized states (population std)."""
    n = s.shape[0]
    mu, sd = s.mean(axis=0), s.std(axis=0)
    sd[sd == 0] = 1.0
    z, zn = (s - mu) / sd, (ns - mu) / sd
    g = 0.5 / BANDWIDTH**2
    A = rbf_kernel(z, z, gamma=g)
    A *= a[:, None] == a[None, :]
    C = rbf_kernel(zn, z, gamma=g)
    C *= ((1.0 - done)[:, None] * pi[:, a])  # C_ij = (1 - done_i) pi(a_j | s'_i) k(s'_i, s_j)
    A -= GAMMA * C
    A[np.diag_indices(n)] += LAMBDA * n
    return A


def best_of(fn, repeats):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def run_bench_rows(build, pattern):
    exe = os.path.join(build, "bench", "bench_suite")
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as f:
        out = f.name
    subprocess.run([exe, f"--benchmark_filter={pattern}", f"--benchmark_out={out}",
                    "--benchmark_out_format=json"], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    with open(out) as f:
        doc = json.load(f)
    os.unlink(out)
    rows = {}
    for row in doc["benchmarks"]:
        scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[row["time_unit"]]
        name = re.sub(r"/(iterations:\d+|process_time|real_time)", "", row["name"])
        rows[name] = dict(row, seconds=row["real_time"] * scale)
    return rows


def fit_q(build, csv, solver, extra=(), output=None):
    cmd = [os.path.join(build, "rkhs"), "fit-q", "--data", csv, "--kernel", "gaussian",
           "--bandwidth", str(BANDWIDTH), "--standardize", "--lambda", str(LAMBDA), "--gamma",
           str(GAMMA), "--next-action", "expected", "--solver", solver, "--threads", "2",
           *extra]
    if output:
        cmd += ["--output", output]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        sys.exit(f"fit-q failed ({p.returncode}): {p.stderr}")
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    return wall, summary


def blas_in_use(allow_any):
    """The BLAS NumPy loaded (threadpoolctl), printed; exits unless it is OpenBLAS."""
    blas = [lib for lib in threadpool_info() if lib.get("user_api") == "blas"]
    if not blas:
        sys.exit("compare_python: threadpoolctl finds no BLAS loaded by NumPy")
    lib = blas[0]
    desc = (f"{lib.get('internal_api')} {lib.get('version')} ({lib.get('filepath')}, "
            f"threading {lib.get('threading_layer')}, architecture {lib.get('architecture')}, "
            f"{lib.get('num_threads')} threads)")
    print(f"NumPy BLAS: {desc}", flush=True)
    if lib.get("internal_api") != "openblas" and not allow_any:
        sys.exit("compare_python: NumPy is not on OpenBLAS; install libopenblas0-pthread "
                 "(RKHS_SETUP_BENCH_EXTRAS=1 ./scripts/setup.sh) or pass --any-blas")
    return desc


def arnoldi_then_richardson(A, r, eta, arnoldi_steps=40, steps=100):
    """The toolkit's KGD work: Arnoldi from r (modified Gram-Schmidt), then Richardson steps."""
    n = r.size
    V = np.zeros((n, arnoldi_steps + 1))
    H = np.zeros((arnoldi_steps + 1, arnoldi_steps))
    V[:, 0] = r / np.linalg.norm(r)
    for j in range(arnoldi_steps):
        w = A @ V[:, j]
        for i in range(j + 1):
            H[i, j] = V[:, i] @ w
            w -= H[i, j] * V[:, i]
        H[j + 1, j] = np.linalg.norm(w)
        V[:, j + 1] = w / H[j + 1, j]
    ritz = np.linalg.eigvals(H[:arnoldi_steps, :arnoldi_steps])
    beta, res = np.zeros(n), r.copy()
    for _ in range(steps):
        beta += eta * res
        res = r - A @ beta
    return np.linalg.norm(res) / np.linalg.norm(r), ritz


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build-perf", help="CMake build dir with rkhs and bench/")
    ap.add_argument("--sizes", type=int, nargs="+", default=[4000, 8000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-assembly", action="store_true")
    ap.add_argument("--skip-kgd", action="store_true")
    ap.add_argument("--json", help="also write the figures here")
    ap.add_argument("--any-blas", action="store_true",
                    help="run even if NumPy is not on OpenBLAS (the figures are then no fair peer)")
    args = ap.parse_args()
    results = {"numpy": np.__version__, "scipy": scipy.__version__,
               "blas": blas_in_use(args.any_blas), "load_at_start": os.getloadavg()[0]}
    print(f"load average at start: {results['load_at_start']:.2f}", flush=True)
    lines = []

    def report(what, py, cpp, note=""):
        lines.append(f"| {what} | {py:.3f} s | {cpp:.3f} s | {py / cpp:.1f}x | {note} |")
        results[what] = {"python_s": py, "cpp_s": cpp, "ratio": py / cpp, "note": note}
        print(lines[-1], flush=True)

    print("| workload | NumPy/SciPy/sklearn | rkhs-rl | ratio (py / C++) | note |")
    print("|---|---:|---:|---:|---|")
    if not args.skip_assembly:
        X = np.random.default_rng(5).standard_normal((8000, 5))
        t_py, _ = best_of(lambda: rbf_kernel(X, gamma=0.5 / 1.5**2), args.repeats)
        rows = run_bench_rows(args.build, "^Gram/gaussian/d:5/actions:1/n:8000/")
        for t in (1, 2):
            row = rows[f"Gram/gaussian/d:5/actions:1/n:8000/threads:{t}"]
            report(f"Gaussian Gram n=8000 d=5 ({t} thread{'s' if t > 1 else ''} C++)", t_py,
                   row["seconds"], "sklearn rbf_kernel vs Kernel::Gram")

    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            csv = os.path.join(tmp, f"cartpole_{n}.csv")
            write_csv(csv, *cartpole_like(n, 2024 + n))
            t_read, data = best_of(lambda: read_csv(csv), 1)
            s, a, r, ns, done, na, pi = data
            t_asm, A = best_of(lambda: assemble(s, a, r, ns, done, pi), args.repeats)
            t_solve, beta_py = best_of(lambda: scipy.linalg.solve(A, r), args.repeats)
            t_lu, _ = best_of(lambda: scipy.linalg.lu_factor(A, check_finite=False),
                              args.repeats)
            rows = run_bench_rows(args.build, f"^LinAlg/LU/n:{n}/threads:2/")
            report(f"bare LU n={n}: scipy.linalg.lu_factor vs Eigen PartialPivLU", t_lu,
                   rows[f"LinAlg/LU/n:{n}/threads:2"]["seconds"], "bench_suite LinAlg/LU")
            wall, summary = fit_q(args.build, csv, "lu")
            results[f"fit_lu_n{n}"] = {"seconds": summary["seconds"],
                                       "assembly_seconds": summary.get("assembly_seconds"),
                                       "wall": wall}
            report(f"dense solve n={n}: scipy.linalg.solve vs Fit(lu)", t_solve,
                   summary["seconds"], "C++ time includes its assembly")
            report(f"assembly + solve n={n}", t_asm + t_solve, summary["seconds"], "")
            if n == 4000 or n == min(args.sizes):
                report(f"end to end n={n} (read CSV, assemble, solve)", t_read + t_asm + t_solve,
                       wall, "C++: whole `rkhs fit-q` process")
            out = os.path.join(tmp, "out.json")
            fit_q(args.build, csv, "lu", output=out)
            with open(out) as f:
                beta_cpp = np.array(json.load(f)["beta"])
            diff = np.abs(beta_py - beta_cpp).max() / np.abs(beta_py).max()
            lines.append(f"  n={n}: max |beta_py - beta_cpp| / max |beta| = {diff:.2e}")
            results[f"beta_agreement_n{n}"] = diff
            print(lines[-1], flush=True)

            if n == max(args.sizes):
                def py_gmres():
                    x, info = scipy.sparse.linalg.gmres(A, r, restart=50, maxiter=1000,
                                                        rtol=1e-6) \
                        if "rtol" in scipy.sparse.linalg.gmres.__code__.co_varnames else \
                        scipy.sparse.linalg.gmres(A, r, restart=50, maxiter=1000, tol=1e-6)
                    return info

                t_gm, info = best_of(py_gmres, args.repeats)
                _, gm = fit_q(args.build, csv, "gmres", extra=["--tol", "1e-6"])
                report(f"GMRES n={n}: assembly + scipy gmres vs fit-q gmres", t_asm + t_gm,
                       gm["seconds"], f"tol 1e-6; C++ {gm['iterations']} iterations, scipy "
                       f"info {info}")
                report(f"rkhs GMRES vs rkhs LU n={n} (fit-q, same file)", summary["seconds"],
                       gm["seconds"], "ratio = LU time / GMRES time (target >= 5x)")
            if n == 8000 and not args.skip_kgd:
                eta = 5.0 / n

                def kgd():
                    return arnoldi_then_richardson(A, r, eta)

                t_kgd, _ = best_of(kgd, args.repeats)
                rows = run_bench_rows(args.build, "^Solve/KernelGD100/n:8000/threads:2/")
                row = rows["Solve/KernelGD100/n:8000/threads:2"]
                report("KGD n=8000: 40 Arnoldi + 100 steps (solve phase)", t_kgd, row["solve_s"],
                       "C++: bench_suite Solve/KernelGD100 on its own CartPole-like set")
                _, summary = fit_q(args.build, csv, "kgd",
                                   extra=["--max-iter", "100", "--eta", repr(eta)])
                report("KGD n=8000: assembly + 140 products, same CSV", t_asm + t_kgd,
                       summary["seconds"], "rkhs fit-q --solver kgd --max-iter 100")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
