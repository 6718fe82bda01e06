"""The experiment runner from Python: rkhs.sweep writes the same results folders as
`rkhs sweep`, resumes (complete runs skipped), and reports bad configs as rkhs.Error."""
import json

import pytest

import rkhs

CONFIG = """
[experiment]
name = "py_sweep"
[env]
name = "bandit"
[training]
max_iterations = 5
[samples]
initial = 20
[kernel]
type = "delta"
[eval]
every = 0
[sweep]
seed = [0, 1]
"schedule.power" = [0.5, 1.1]
"""


def test_sweep_runs_and_resumes(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    out = rkhs.sweep(str(cfg), results=str(tmp_path / "results"), jobs=2, threads=1)
    assert out["total"] == 4 and out["completed"] == 4 and out["failed"] == 0
    runs = sorted(p for p in (tmp_path / "results" / "py_sweep").iterdir() if p.is_dir())
    assert len(runs) == 4
    by_id = {s["run_id"]: s for s in out["summaries"]}
    assert set(by_id) == {r.name for r in runs}
    for r in runs:
        assert (r / "metrics.csv").exists() and (r / "config.toml").exists()
        # the returned summaries are the runs' summary.json, field for field
        assert json.loads((r / "summary.json").read_text()) == by_id[r.name]
    again = rkhs.sweep(str(cfg), results=str(tmp_path / "results"))
    assert again["skipped"] == 4 and again["completed"] == 0
    # the table `rkhs sweep` prints: one line per swept setting, seeds pooled
    assert "schedule_power=0.5" in out["table"] and "schedule_power=1.1" in out["table"]


def test_bad_config_names_the_key(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(CONFIG.replace("initial = 20", "initial = -3"))
    with pytest.raises(rkhs.Error, match="samples.initial"):
        rkhs.sweep(str(cfg), results=str(tmp_path / "results"))
    assert not (tmp_path / "results" / "py_sweep").exists() or not any((tmp_path / "results" / "py_sweep").iterdir())
    with pytest.raises(rkhs.Error, match="no such file"):
        rkhs.run(str(tmp_path / "missing.toml"))


def test_kinds_and_defaults():
    kinds = rkhs.experiment_kinds()
    assert "ppo" in kinds and "irl-tabular" in kinds and "sample-complexity" in kinds
    assert "[schedule]" in rkhs.default_config("ppo")
