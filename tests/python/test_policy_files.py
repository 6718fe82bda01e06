"""Policy files from Python: save / load / pickle give bit-identical logits, a run's policy.bin
loads with the same logits as `rkhs eval` evaluates, predict follows Stable-Baselines3's call
(one observation -> int, a batch -> int64 array, deterministic = argmax), and RkhsPpo.train
warm-starts from a loaded policy (a landmark-span one too)."""
import json
import pickle

import numpy as np
import pytest

import rkhs
from conftest import run_rkhs

OPTIONS = {"training": {"max_iterations": 2}, "samples": {"initial": 100},
           "eval": {"every": 0}, "experiment.seed": 3}


@pytest.fixture(scope="module")
def trained():
    ppo = rkhs.RkhsPpo(OPTIONS)
    ppo.train(rkhs.make("cartpole"))
    return ppo.policy


def probe_states(n=300):
    return np.random.default_rng(0).normal(scale=0.5, size=(n, 4))


def test_save_load_and_pickle_give_bit_identical_logits(tmp_path, trained):
    path = tmp_path / "p.bin"
    trained.save(str(path))
    back = rkhs.SoftmaxPolicy.load(str(path))
    states = probe_states()
    assert np.array_equal(trained.logits(states), back.logits(states))
    assert back.num_steps == trained.num_steps and back.representation == "exact"
    clone = pickle.loads(pickle.dumps(trained))
    assert np.array_equal(trained.logits(states), clone.logits(states))
    assert clone.to_bytes() == trained.to_bytes() == path.read_bytes()
    assert isinstance(rkhs.load_policy(str(path)), rkhs.SoftmaxPolicy)


def test_predict_follows_stable_baselines3(trained):
    states = probe_states(50)
    greedy = trained.predict(states, deterministic=True)
    assert greedy.dtype == np.int64 and greedy.shape == (50,)
    assert np.array_equal(greedy, np.argmax(trained.logits(states), axis=1))
    one = trained.predict(states[0], deterministic=True)
    assert isinstance(one, int) and one == greedy[0]
    sampled = trained.predict(states, seed=4)
    assert np.array_equal(sampled, trained.predict(states, seed=4))
    assert set(np.unique(sampled)) <= {0, 1}
    with pytest.raises(rkhs.Error, match="observations of size 3"):
        trained.predict(np.zeros(3))


def test_bad_files_raise_one_line(tmp_path):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"RKHSPOL\n\x01")
    with pytest.raises(rkhs.Error, match="truncated"):
        rkhs.SoftmaxPolicy.load(str(bad))
    with pytest.raises(rkhs.Error, match="not a policy file"):
        rkhs.SoftmaxPolicy.from_bytes(b"hello world, not a policy")


def test_run_policy_loads_and_eval_matches_the_run(tmp_path, source_dir):
    config = tmp_path / "c.toml"
    config.write_text('[experiment]\nkind = "ppo-clip"\nname = "clip"\nseed = 1\n'
                      '[env]\nname = "cartpole"\n[ppo_clip]\ntotal_timesteps = 512\n'
                      'num_steps = 64\neval_every = 2\neval_episodes = 2\n')
    p = run_rkhs("run", config, "--results", tmp_path, "--no-progress", "--threads", "1")
    assert p.returncode == 0, p.stderr
    (run_dir,) = [d for d in (tmp_path / "clip").iterdir() if d.is_dir()]
    pi = rkhs.MlpPolicy.load(str(run_dir / "policy.bin"))
    assert pi.sizes == [4, 64, 64, 2]
    assert np.array_equal(pickle.loads(pickle.dumps(pi)).logits(probe_states()),
                          pi.logits(probe_states()))
    e = run_rkhs("eval", "--policy", run_dir / "policy.bin", "--episodes", "2", "--seed", "1")
    assert e.returncode == 0, e.stderr
    out = json.loads(e.stdout)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert out["mean_return"] == summary["final_eval_return"]
    assert (out["env"], out["backend"], out["episodes"]) == ("cartpole", "analytic", 2)


def test_train_warm_starts_from_a_loaded_policy(tmp_path, trained):
    path = tmp_path / "p.bin"
    trained.save(str(path))
    ppo = rkhs.RkhsPpo(OPTIONS)
    ppo.train(rkhs.make("cartpole"), initial_policy=rkhs.SoftmaxPolicy.load(str(path)))
    assert ppo.policy.num_steps == trained.num_steps + 2
    landmark = rkhs.RkhsPpo({**OPTIONS, "policy": {"representation": "landmark"},
                             "training": {"max_iterations": 2, "standardize": "first-batch"}})
    with pytest.raises(rkhs.Error, match="representation exact, the options' "
                                         "policy.representation is landmark"):
        landmark.train(rkhs.make("cartpole"), initial_policy=trained)


def test_readme_python_environment_example_runs(tmp_path, source_dir, monkeypatch):
    """The README's own-environment block, run as written: it trains on a Python class, saves,
    loads and predicts; from x = 2 the greedy action of the trained policy is 1 (right, towards
    the goal at 5)."""
    text = (source_dir / "README.md").read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```python\n")[1:]]
    (block,) = [b for b in blocks if "class Corridor" in b]
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec("import numpy as np, rkhs\n" + block, scope)
    assert (tmp_path / "corridor.bin").is_file()
    assert int(scope["action"]) == 1
    assert list(scope["result"].records["iteration"]) == [1, 2, 3, 4, 5]


LANDMARK = {"training": {"max_iterations": 2, "standardize": "first-batch"},
            "samples": {"initial": 150}, "eval": {"every": 0}, "experiment.seed": 3,
            "policy": {"representation": "landmark"},
            "landmarks": {"ald_threshold": 0.05, "max_size": 400}}


def test_a_landmark_policy_warm_starts_from_its_file(tmp_path):
    """A landmark-span policy saved and loaded warm-starts RkhsPpo.train: before the first step
    the trainer's policy is the loaded one bit for bit (the callback sees iteration 1 only after
    its step, so the check is the 0-iteration one: a step of 1e-300 with the dictionary full
    leaves every coefficient, hence the logits, bit for bit); policy.initial does the same from
    the options."""
    first = rkhs.RkhsPpo(LANDMARK)
    first.train(rkhs.make("cartpole"))
    path = tmp_path / "landmark.bin"
    first.policy.save(str(path))
    loaded = rkhs.SoftmaxPolicy.load(str(path))
    assert loaded.representation == "landmark"
    m0 = loaded.num_centers
    tiny = {**LANDMARK, "schedule": {"rule": "power", "c": 1e-300},
            "landmarks": {"ald_threshold": 0.05, "max_size": m0}}
    warm = rkhs.RkhsPpo(tiny)
    warm.train(rkhs.make("cartpole"), initial_policy=loaded)
    states = probe_states()
    assert np.array_equal(warm.policy.logits(states), loaded.logits(states))
    assert warm.policy.num_steps == loaded.num_steps + 2
    # A real step moves it, and policy.initial reads the same file.
    moved = rkhs.RkhsPpo(LANDMARK)
    moved.train(rkhs.make("cartpole"), initial_policy=loaded)
    assert not np.array_equal(moved.policy.logits(states), loaded.logits(states))
    from_key = rkhs.RkhsPpo({**LANDMARK, "policy": {"representation": "landmark",
                                                    "initial": str(path)}})
    from_key.train(rkhs.make("cartpole"))
    assert np.array_equal(from_key.policy.logits(states), moved.policy.logits(states))
    with pytest.raises(rkhs.Error, match="landmarks.max_size = 3"):
        rkhs.RkhsPpo({**LANDMARK, "landmarks": {"max_size": 3}}).train(
            rkhs.make("cartpole"), initial_policy=loaded)
    with pytest.raises(rkhs.Error, match="no such file"):
        rkhs.RkhsPpo({**LANDMARK, "policy": {"representation": "landmark",
                                             "initial": str(tmp_path / "none.bin")}}).train(
            rkhs.make("cartpole"))


CLIP = {"num_steps": 128, "eval_episodes": 5, "seed": 1}


def test_ppo_clip_warm_starts_from_a_saved_policy(tmp_path):
    """PpoClip.train(env, initial_policy=MlpPolicy.load(path)) starts its actor as the saved
    one: with a learning rate of 1e-300 the update leaves every weight's logits bit for bit, so
    the first evaluation (the same seed: the same episodes) equals the saved policy's last one;
    with the default rate it continues from it (far above a fresh start's first evaluation).
    The option `initial` does the same from the file."""
    first = rkhs.PpoClip(CLIP, total_timesteps=512 * 80, eval_every=80)
    saved = first.train(rkhs.make("cartpole"))
    path = tmp_path / "clip.bin"
    first.policy.save(str(path))
    loaded = rkhs.MlpPolicy.load(str(path))
    last_eval = saved.records["eval_return"][-1]

    tiny = rkhs.PpoClip(CLIP, total_timesteps=512, eval_every=1, learning_rate=1e-300)
    result = tiny.train(rkhs.make("cartpole"), initial_policy=loaded)
    states = probe_states()
    assert np.array_equal(tiny.policy.logits(states), loaded.logits(states))
    assert result.records["eval_return"][0] == last_eval

    fresh = rkhs.PpoClip(CLIP, total_timesteps=512 * 2, eval_every=1)
    fresh_first = fresh.train(rkhs.make("cartpole")).records["eval_return"][0]
    warm = rkhs.PpoClip(CLIP, total_timesteps=512 * 2, eval_every=1)
    warm_first = warm.train(rkhs.make("cartpole"), initial_policy=loaded).records["eval_return"][0]
    assert last_eval > 4 * fresh_first and warm_first > 4 * fresh_first, \
        (last_eval, warm_first, fresh_first)
    assert not np.array_equal(warm.policy.logits(states), loaded.logits(states))

    from_key = rkhs.PpoClip(CLIP, total_timesteps=512 * 2, eval_every=1, initial=str(path))
    from_key.train(rkhs.make("cartpole"))
    assert np.array_equal(from_key.policy.logits(states), warm.policy.logits(states))


def test_ppo_clip_warm_start_refuses_what_does_not_fit(tmp_path, trained):
    first = rkhs.PpoClip(CLIP, total_timesteps=512, hidden_width=16)
    first.train(rkhs.make("cartpole"))
    with pytest.raises(rkhs.Error, match=r"initial policy: layer sizes \[4, 16, 16, 2\]; "
                                         r"environment 'cartpole' \(4 observations, 2 actions\) "
                                         r"with hidden_width = 64, hidden_layers = 2 gives "
                                         r"\[4, 64, 64, 2\]"):
        rkhs.PpoClip(CLIP, total_timesteps=512).train(rkhs.make("cartpole"),
                                                       initial_policy=first.policy)
    with pytest.raises(rkhs.Error, match="layer sizes"):
        rkhs.PpoClip(CLIP, total_timesteps=512, hidden_width=16).train(
            rkhs.make("acrobot"), initial_policy=first.policy)
    softmax = tmp_path / "softmax.bin"
    trained.save(str(softmax))
    with pytest.raises(rkhs.Error, match=r"initial = '.*softmax.bin': a policy file of kind "
                                         r"'rkhs-softmax', not a PPO-clip network"):
        rkhs.PpoClip(CLIP, total_timesteps=512, initial=str(softmax)).train(rkhs.make("cartpole"))
    with pytest.raises(rkhs.Error, match="no such file"):
        rkhs.PpoClip(CLIP, total_timesteps=512, initial=str(tmp_path / "none.bin")).train(
            rkhs.make("cartpole"))
    path = tmp_path / "clip16.bin"
    first.policy.save(str(path))
    with pytest.raises(rkhs.Error, match="one at most"):
        rkhs.PpoClip(CLIP, total_timesteps=512, hidden_width=16, initial=str(path)).train(
            rkhs.make("cartpole"), initial_policy=first.policy)
    with pytest.raises(rkhs.Error, match="initial_hash = \"0123456789abcdef\": without initial"):
        rkhs.PpoClip(CLIP, initial_hash="0123456789abcdef").train(rkhs.make("cartpole"))


def test_ppo_clip_config_warm_starts_from_a_policy_file(tmp_path, source_dir):
    """ppo_clip.initial in a ppo-clip config: the run starts from the file (with learning rate
    1e-300 its policy.bin has the file's logits), the resolved config records the file's hash,
    and a file that does not fit is refused before the run."""
    first = rkhs.PpoClip(CLIP, total_timesteps=1024)
    first.train(rkhs.make("cartpole"))
    path = tmp_path / "start.bin"
    first.policy.save(str(path))

    def run(name, extra):
        config = tmp_path / f"{name}.toml"
        config.write_text(f'[experiment]\nkind = "ppo-clip"\nname = "{name}"\nseed = 1\n'
                          '[env]\nname = "cartpole"\n[ppo_clip]\ntotal_timesteps = 512\n'
                          f'num_steps = 128\n{extra}')
        return run_rkhs("run", config, "--results", tmp_path, "--no-progress", "--threads", "1")

    p = run("warm", f'learning_rate = 1e-300\ninitial = "{path}"\n')
    assert p.returncode == 0, p.stderr
    (run_dir,) = [d for d in (tmp_path / "warm").iterdir() if d.is_dir()]
    states = probe_states()
    assert np.array_equal(rkhs.MlpPolicy.load(str(run_dir / "policy.bin")).logits(states),
                          first.policy.logits(states))
    assert "initial_hash = " in (run_dir / "config.toml").read_text()
    p = run("wide", f'hidden_width = 32\ninitial = "{path}"\n')
    assert p.returncode != 0
    assert "config key 'ppo_clip.initial' = '" in p.stderr and "layer sizes" in p.stderr, p.stderr
    p = run("gone", f'initial = "{tmp_path / "none.bin"}"\n')
    assert p.returncode != 0 and "config key 'ppo_clip.initial' = '" in p.stderr \
        and "no such file" in p.stderr, p.stderr
