#!/usr/bin/env python3
"""rkhs.fit_q against the same fixed-point KRR written in NumPy: build
beta = (K + lambda n I - gamma C)^-1 r for CartPole-like transitions (sampled next action),
solve it with numpy.linalg.solve, and compare Q_hat and the time.

    PYTHONPATH=build/python /usr/bin/python3 examples/python/fit_q.py --n 2000
"""
import argparse
import time

import numpy as np

import rkhs


def gaussian(X, Y, h):
    d2 = (X * X).sum(1)[:, None] + (Y * Y).sum(1)[None, :] - 2 * X @ Y.T
    return np.exp(-np.maximum(d2, 0) / (2 * h * h))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--bandwidth", type=float, default=1.0)
    ap.add_argument("--lambda_", type=float, default=1e-3)
    ap.add_argument("--gamma", type=float, default=0.99)
    args = ap.parse_args()

    # CartPole-like data from the environment itself: a uniform random policy.
    env = rkhs.make("cartpole")
    g = np.random.default_rng(0)
    S, A, R, S2, D, A2 = [], [], [], [], [], []
    obs, _ = env.reset(seed=0)
    while len(S) < args.n:
        a = int(g.integers(2))
        nxt, r, te, tr, _ = env.step(a)
        S.append(obs); A.append(a); R.append(r); S2.append(nxt); D.append(float(te)); A2.append(int(g.integers(2)))
        obs = env.reset()[0] if te or tr else nxt
    S, S2 = np.array(S, dtype=np.float64), np.array(S2, dtype=np.float64)
    A, A2, R, D = np.array(A), np.array(A2), np.array(R), np.array(D)
    data = rkhs.Transitions(S, A, R, S2, D, next_actions=A2)

    t0 = time.perf_counter()
    krr = rkhs.fit_q(data, kernel=rkhs.Kernel("gaussian", bandwidth=args.bandwidth),
                     lambda_=args.lambda_, gamma=args.gamma, solver="lu")
    t_rkhs = time.perf_counter() - t0
    q_rkhs = krr.predict(S, A)

    t0 = time.perf_counter()
    n = len(S)
    K = gaussian(S, S, args.bandwidth) * (A[:, None] == A[None, :])
    C = gaussian(S2, S, args.bandwidth) * (A2[:, None] == A[None, :]) * (1 - D)[:, None]
    beta = np.linalg.solve(K + args.lambda_ * n * np.eye(n) - args.gamma * C, R)
    q_np = K @ beta
    t_np = time.perf_counter() - t0

    print(krr.report)
    print(f"n = {n}: rkhs.fit_q {t_rkhs:.3f} s, NumPy {t_np:.3f} s; "
          f"max |Q_rkhs - Q_numpy| = {np.abs(q_rkhs - q_np).max():.2e} "
          f"(max |Q| = {np.abs(q_np).max():.1f})")


if __name__ == "__main__":
    main()
