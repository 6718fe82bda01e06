"""Shared fixtures of the Python-binding tests (run by ctest with PYTHONPATH=build/python,
RKHS_BIN = the rkhs program, RKHS_SOURCE_DIR = the source tree)."""
import os
import pathlib
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

import rkhs

SOURCE = pathlib.Path(os.environ.get("RKHS_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
RKHS_BIN = os.environ.get("RKHS_BIN", str(SOURCE / "build" / "rkhs"))


def run_rkhs(*args, cwd=None):
    """Runs the rkhs program; returns the CompletedProcess (stdout, stderr as text)."""
    return subprocess.run([RKHS_BIN, *map(str, args)], cwd=cwd, capture_output=True, text=True,
                          env={**os.environ, "OMP_WAIT_POLICY": "passive"})


@pytest.fixture
def source_dir():
    return SOURCE


def cartpole_like_transitions(n, seed=0, probs=False):
    """A small random data set shaped like CartPole's (4-D states, 2 actions), some terminal."""
    g = np.random.default_rng(seed)
    s = g.normal(size=(n, 4))
    a = g.integers(0, 2, size=n)
    s2 = s + 0.05 * g.normal(size=(n, 4))
    r = np.cos(s[:, 0]) + 0.1 * a
    done = (g.random(n) < 0.05).astype(float)
    a2 = g.integers(0, 2, size=n)
    pi = None
    if probs:
        p0 = 1.0 / (1.0 + np.exp(-s2[:, 1]))
        pi = np.stack([p0, 1.0 - p0], axis=1)
    return rkhs.Transitions(s, a, r, s2, done, next_actions=a2, next_action_probs=pi)


def interrupted(train, after, send=lambda: os.kill(os.getpid(), signal.SIGINT)):
    """Runs train() while a timer thread sends SIGINT after `after` seconds; returns the
    KeyboardInterrupt train() raised and the seconds it took (pytest fails if it did not
    raise)."""
    timer = threading.Timer(after, send)
    start = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt) as info:
            train()
    finally:
        timer.cancel()
    return info.value, time.monotonic() - start
