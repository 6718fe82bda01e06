#!/usr/bin/env python3
"""Seed 004's CartPole step-size experiment from Python: RKHS-PPO with Delta_k = k^-p for
p = 0.2, 0.5, 1.5 over seeds, on Box2D CartPole, with the settings of
experiments/configs/cartpole_stepsize.toml, and the learning-curve plot (mean training return
per iteration, mean +- std over seeds, the 475 threshold).

    PYTHONPATH=build/python /usr/bin/python3 examples/python/cartpole_stepsize.py \
        --seeds 3 --iterations 15 --out cartpole_stepsize_python.png

Each run is the same computation as `rkhs sweep experiments/configs/cartpole_stepsize.toml`
for that (p, seed) (the tests check records against the program bit for bit)."""
import argparse
import concurrent.futures as cf
import os
import pathlib
import time

import numpy as np

import rkhs

CONFIG = pathlib.Path(__file__).resolve().parents[2] / "experiments" / "configs" / "cartpole_stepsize.toml"


def train(power, seed, iterations):
    ppo, env = rkhs.RkhsPpo.from_config(str(CONFIG), [
        f"schedule.power={power}", f"seed={seed}", f"training.max_iterations={iterations}"])
    result = ppo.train(env)
    return power, seed, result.records, result.summary


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--powers", type=float, nargs="+", default=[0.2, 0.5, 1.5])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="runs in parallel (Python threads: train releases the GIL)")
    ap.add_argument("--out", default="cartpole_stepsize_python.png")
    args = ap.parse_args()

    rkhs.set_num_threads(1)  # one OpenMP thread per run; the runs themselves are parallel
    t0 = time.perf_counter()
    with cf.ThreadPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(train, p, s, args.iterations) for p in args.powers for s in range(args.seeds)]
        results = [f.result() for f in futures]
    wall = time.perf_counter() - t0

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for power in args.powers:
        runs = [r for p, _, r, _ in results if p == power]
        curves = np.array([r["mean_return"] for r in runs])
        it = runs[0]["iteration"]
        mean = np.nanmean(curves, axis=0)
        std = np.nanstd(curves, axis=0)
        line, = ax.plot(it, mean, label=f"Δ_k = k^-{power:g}")
        ax.fill_between(it, np.clip(mean - std, 0, 500), np.clip(mean + std, 0, 500),
                        color=line.get_color(), alpha=0.2)
        reached = [s["steps_to_threshold"] for p, _, _, s in results if p == power and s["steps_to_threshold"]]
        print(f"p = {power:g}: {len(reached)}/{len(runs)} seeds reached 475"
              + (f", median {int(np.median(reached))} env steps" if reached else ""))
    ax.axhline(475, color="k", ls="--", lw=0.8, label="threshold 475")
    ax.set_xlabel("iteration k")
    ax.set_ylabel("mean training return")
    ax.set_title(f"RKHS-PPO, CartPole (box2d), {args.seeds} seeds, from Python")
    ax.set_ylim(0, 520)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"{len(results)} runs in {wall:.1f} s wall; wrote {args.out}")


if __name__ == "__main__":
    main()
