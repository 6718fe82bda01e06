"""The CartPole-like transitions the Python-side benchmarks write (compare_python.py,
mpi_scaling.py): one recipe, the toolkit's MakeCartPoleLikeTransitions."""
import numpy as np


def cartpole_like(n, seed):
    """CartPole-like i.i.d. transitions (the toolkit's MakeCartPoleLikeTransitions recipe:
    uniform states near upright, 50% exploratory behaviour, one Euler step, target softmax
    policy with weights (0.5, 1, 20, 3))."""
    rng = np.random.default_rng(seed)
    ranges = np.array([2.0, 1.0, 0.2, 1.0])
    w = np.array([0.5, 1.0, 20.0, 3.0])
    s = rng.uniform(-1.0, 1.0, size=(n, 4)) * ranges
    p1 = 1.0 / (1.0 + np.exp(-(s @ w)))
    explore = rng.uniform(size=n) < 0.5
    a = np.where(explore, rng.integers(0, 2, size=n), (rng.uniform(size=n) < p1).astype(int))
    force = np.where(a == 1, 10.0, -10.0)
    x, x_dot, th, th_dot = s.T
    c, sn = np.cos(th), np.sin(th)
    q = (force + 0.05 * th_dot**2 * sn) / 1.1
    th_acc = (9.8 * sn - c * q) / (0.5 * (4.0 / 3.0 - 0.1 * c * c / 1.1))
    x_acc = q - 0.05 * th_acc * c / 1.1
    ns = np.stack([x + 0.02 * x_dot, x_dot + 0.02 * x_acc, th + 0.02 * th_dot,
                   th_dot + 0.02 * th_acc], axis=1)
    done = ((np.abs(ns[:, 0]) > 2.4) | (np.abs(ns[:, 2]) > 0.20943951023931953)).astype(float)
    pn1 = 1.0 / (1.0 + np.exp(-(ns @ w)))
    na = (rng.uniform(size=n) < pn1).astype(int)
    pi = np.stack([1.0 - pn1, pn1], axis=1)
    return s, a, np.ones(n), ns, done, na, pi
