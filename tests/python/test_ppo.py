"""RKHS-PPO from Python: the records equal the rkhs program's metrics.csv for the same config
and seed (bit for bit), the callback sees every iteration and can stop training, the GIL is
released while C++ trains, and bad options raise rkhs.Error naming the key."""
import csv
import threading

import numpy as np
import pytest

import rkhs
from conftest import interrupted, run_rkhs

# A short run of the README's main job (cartpole_quick.toml): 4 iterations of 1000 transitions.
OVERRIDES = ["seed=1", "schedule.power=0.5", "training.max_iterations=4"]


def read_metrics(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_records_equal_the_program_bit_for_bit(tmp_path, source_dir):
    config = source_dir / "experiments" / "configs" / "cartpole_quick.toml"
    p = run_rkhs("run", config, "--results", tmp_path, "--no-progress", "--threads", "1",
                 *[x for o in OVERRIDES for x in ("--set", o)])
    assert p.returncode == 0, p.stderr
    (run_dir,) = [d for d in (tmp_path / "cartpole_quick").iterdir() if d.is_dir()]
    rows = read_metrics(run_dir / "metrics.csv")
    ppo, env = rkhs.RkhsPpo.from_config(str(config), OVERRIDES)
    assert env.backend == "box2d" and ppo.options["training.max_iterations"] == 4
    result = ppo.train(env)
    rec = result.records
    assert len(rows) == 4 and len(rec["iteration"]) == 4
    # Timings (every one named *_seconds in metrics.csv) differ between runs.
    timing = {c for c in rows[0] if c.endswith("_seconds")}
    for column in rows[0]:
        if column in timing or column not in rec:
            continue
        want = np.array([float(r[column]) for r in rows])  # 17 significant digits: exact
        got = rec[column].astype(float)
        assert np.array_equal(np.isnan(want), np.isnan(got)), column
        assert np.array_equal(want[~np.isnan(want)], got[~np.isnan(got)]), column
    assert rec["iteration"].dtype == np.int64 and rec["step_size"].dtype == np.float64
    assert result.summary["env_steps"] == 4000 and result.status == "completed"


def small_ppo(**extra):
    return rkhs.RkhsPpo({"training": {"max_iterations": 6}, "samples": {"initial": 300},
                         "eval": {"every": 0}}, **extra)


def test_callback_sees_every_iteration_and_can_stop():
    seen = []
    ppo = small_ppo()
    result = ppo.train(rkhs.make("cartpole"), callback=lambda r: seen.append(r["iteration"]))
    assert seen == [1, 2, 3, 4, 5, 6]
    assert result.summary["iterations"] == 6
    stopped = ppo.train(rkhs.make("cartpole"), callback=lambda r: r["iteration"] == 2)
    assert stopped.status == "stopped" and len(stopped.records["iteration"]) == 2
    pi = ppo.policy.probabilities(np.zeros((3, 4)))
    np.testing.assert_allclose(pi.sum(1), 1.0, atol=1e-12)


def test_callback_exception_propagates():
    def boom(record):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        small_ppo().train(rkhs.make("cartpole"), callback=boom)


def test_training_releases_the_gil():
    ticks = [0]
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks[0] += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        marks = []
        small_ppo().train(rkhs.make("cartpole"), callback=lambda r: marks.append(ticks[0]))
    finally:
        done.set()
        t.join()
    # The counter advanced between callbacks, i.e. while C++ was training (with the GIL held
    # by train it could advance only inside the callbacks' short Python frames).
    gains = np.diff(marks)
    assert np.all(gains > 1000), gains


def test_bad_options_name_the_key(source_dir):
    with pytest.raises(rkhs.Error, match="schedule.power"):
        rkhs.RkhsPpo(schedule__power="fast")
    with pytest.raises(rkhs.Error, match="unknown option 'schedule.powr'"):
        rkhs.RkhsPpo({"schedule": {"powr": 0.5}})
    with pytest.raises(rkhs.Error, match="training.max_iterations = 0"):
        rkhs.RkhsPpo({"training.max_iterations": 0})
    with pytest.raises(rkhs.Error, match="sweeps 9 runs"):
        rkhs.RkhsPpo.from_config(
            str(source_dir / "experiments" / "configs" / "cartpole_quick.toml"),
            ["training.max_iterations=2"])


def test_bandit_action_counts_and_records_are_a_table():
    ppo = rkhs.RkhsPpo({"training.max_iterations": 5, "samples.initial": 40, "kernel.type": "delta",
                        "eval.every": 0})
    result = ppo.train(rkhs.make("bandit", num_arms=5, arm_seed=3))
    counts = result.action_counts
    assert counts.shape == (5, 5) and counts.dtype == np.int64
    assert np.array_equal(counts.sum(1), result.records["samples"])
    assert all(v.ndim == 1 and len(v) == 5 for v in result.records.values())


def test_ctrl_c_stops_training_at_the_next_iteration_and_keeps_the_records():
    ppo = rkhs.RkhsPpo({"training.max_iterations": 10000, "samples.initial": 200,
                        "eval.every": 0})
    error, elapsed = interrupted(lambda: ppo.train(rkhs.make("cartpole")), after=1.0)
    result = error.result
    assert result.status == "stopped"
    assert 1 <= len(result.records["iteration"]) < 10000
    assert "interrupted" in result.summary["training_message"]
    assert ppo.policy.num_actions == 2
    # Stopped within a few iterations of the signal, not at the end of 10,000 iterations.
    assert elapsed < 60, elapsed
