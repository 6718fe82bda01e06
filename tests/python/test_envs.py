"""Environments with Gymnasium's API: the checker on every registered environment and backend,
agreement with the C++ trace (`rkhs env trace`), the vector environment against single ones."""
import csv
import io
import re
import warnings

import numpy as np
import pytest

import rkhs
from conftest import run_rkhs


def all_envs():
    return [(n, b) for n in rkhs.env_names() for b in rkhs.env_backends(n)]


@pytest.mark.parametrize("name,backend", all_envs())
def test_env_checker_passes_on_every_environment(name, backend):
    env = rkhs.make(name, backend=backend)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        remarks = rkhs.check_env(env)
    # the only accepted remarks: a fixed start and a constant observation (bandit), or episodes
    # that only truncate
    for w in remarks:
        assert ("deterministic start" in w or "no episode ended" in w
                or (name == "bandit" and "low and high are equal" in w)), w


def test_checker_catches_a_broken_environment():
    """A float64 observation of a float32 Box is a warning (as in Gymnasium's passive checker),
    an info that is not a dict an error (tests/python/test_env_checker.py has the rest)."""
    class WrongDtype:
        def __init__(self):
            self.inner = rkhs.make("cartpole")
            self.action_space = self.inner.action_space
            self.observation_space = self.inner.observation_space

        def reset(self, seed=None, options=None):
            obs, info = self.inner.reset(seed=seed)
            return obs.astype(np.float64), info

        def step(self, a):
            return self.inner.step(a)

    with pytest.warns(UserWarning, match="dtype float64"):
        assert any("dtype float64" in w for w in rkhs.check_env(WrongDtype()))

    class InfoNotADict(WrongDtype):
        def reset(self, seed=None, options=None):
            return self.inner.reset(seed=seed)[0], None

    with pytest.raises(AssertionError, match="reset: info is a NoneType, expected dict"):
        rkhs.check_env(InfoNotADict())


def test_gymnasium_api_types():
    env = rkhs.make("cartpole")
    assert env.action_space.n == 2 and env.observation_space.shape == (4,)
    assert env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=42)
    assert obs.dtype == np.float32 and obs.shape == (4,) and info == {}
    obs, r, te, tr, info = env.step(0)
    assert isinstance(r, float) and isinstance(te, bool) and isinstance(tr, bool)
    assert env.spec["max_episode_steps"] == 500 and env.spec["reward_threshold"] == 475.0
    raw = rkhs.make("cartpole", float32_observations=False)
    assert raw.reset(seed=42)[0].dtype == np.float64


@pytest.mark.parametrize("name,backend,state", [
    ("cartpole", "analytic", "0.01,-0.02,0.03,0.04"),
    ("cartpole", "box2d", "0.01,-0.02,0.03,0.04"),
    ("acrobot", "analytic", "0.1,-0.2,0.3,-0.4"),
    ("acrobot", "box2d", "0.1,-0.2,0.3,-0.4"),
])
def test_steps_equal_the_program_trace(name, backend, state):
    # `rkhs env trace` (docs/interfaces.md) prints the states after a fixed action sequence with 17
    # significant digits; the Python environment must give exactly the same float64 states.
    actions = [k % (2 if name == "cartpole" else 3) for k in range(40)]
    p = run_rkhs("env", "trace", "--env", name, "--backend", backend, f"--state={state}",
                 "--actions", ",".join(map(str, actions)))
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(io.StringIO(p.stdout)))
    env = rkhs.make(name, backend=backend)
    env.set_state(np.array([float(v) for v in state.split(",")]))
    names = env.spec["state_names"]
    for row in rows[1:]:
        obs, r, te, tr, _ = env.step(int(row["action"]))
        assert np.array_equal(env.state, np.array([float(row[n]) for n in names])), row["step"]
        assert r == float(row["reward"]) and te == (row["terminated"] == "1")


def test_errors_name_the_field():
    with pytest.raises(rkhs.Error, match="unknown"):
        rkhs.make("pendulum")
    with pytest.raises(rkhs.Error, match="substeps"):
        rkhs.make("cartpole", substeps=-3)
    env = rkhs.make("cartpole")
    with pytest.raises(rkhs.Error, match="Reset"):
        env.step(0)  # before reset
    env.reset(seed=0)
    with pytest.raises(rkhs.Error, match="action = 2"):
        env.step(2)


def test_clone_and_set_state():
    env = rkhs.make("acrobot")
    env.reset(seed=3)
    for _ in range(5):
        env.step(2)
    twin = env.clone()
    a = [env.step(k % 3)[0] for k in range(20)]
    b = [twin.step(k % 3)[0] for k in range(20)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    obs = env.set_state(np.zeros(4))
    assert obs.shape == (6,) and np.allclose(obs, [1, 0, 1, 0, 0, 0])


@pytest.mark.parametrize("backend", ["analytic", "box2d"])
def test_vector_env_equals_single_envs_with_next_step_autoreset(backend):
    n, seed = 8, 11
    venv = rkhs.make_vec("cartpole", n, backend=backend)
    singles = [rkhs.make("cartpole", backend=backend) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    assert obs.shape == (n, 4) and obs.dtype == np.float32
    for i, e in enumerate(singles):
        assert np.array_equal(obs[i], e.reset(seed=seed + i)[0])
    pending = [False] * n
    g = np.random.default_rng(0)
    for t in range(400):
        actions = g.integers(0, 2, size=n)
        obs, rew, te, tr, _ = venv.step(actions)
        for i, e in enumerate(singles):
            if pending[i]:
                o, r, a, b = e.reset()[0], 0.0, False, False
                pending[i] = False
            else:
                o, r, a, b, _ = e.step(int(actions[i]))
                pending[i] = a or b
            assert np.array_equal(obs[i], o) and rew[i] == r and te[i] == a and tr[i] == b, (t, i)


def test_vector_env_does_not_depend_on_threads():
    def run(threads):
        rkhs.set_num_threads(threads)
        # above the 16,384 copies from which VectorEnv.step runs on several threads
        venv = rkhs.make_vec("acrobot", 17000)
        venv.reset(seed=5)
        g = np.random.default_rng(1)
        out = []
        for _ in range(20):
            out.append(venv.step(g.integers(0, 3, size=17000))[0])
        return np.stack(out)

    before = rkhs.get_num_threads()
    try:
        assert np.array_equal(run(1), run(2))
    finally:
        rkhs.set_num_threads(before)


def test_vector_env_errors():
    venv = rkhs.make_vec("cartpole", 4)
    with pytest.raises(rkhs.Error, match="reset"):
        venv.step([0, 0, 0, 0])
    venv.reset(seed=0)
    with pytest.raises(rkhs.Error, match=r"shape \(4,\)"):
        venv.step([0, 1])
    with pytest.raises(rkhs.Error, match=r"actions\[2\] = 5"):
        venv.step([0, 1, 5, 0])
    with pytest.raises(rkhs.Error, match="num_envs = 0"):
        rkhs.make_vec("cartpole", 0)
    assert venv.single_action_space.n == 2 and venv.observation_space.shape == (4, 4)
    assert venv.action_space.contains(np.array([0, 1, 1, 0]))


def test_vector_env_reset_mask_follows_gymnasium_sync_vector_env():
    """options["reset_mask"] as Gymnasium 1.x's SyncVectorEnv.reset: only the copies where it is
    True are reset (with the seed s + i of a full reset, the rest of the options), the others
    keep their state, observation row and pending autoreset bit for bit (checked against a twin
    vector env that is never reset, stepped alike); info holds the reset copies only, with
    Gymnasium's "_key" masks; the mask's type, dtype, shape and an all-False mask are refused
    with Gymnasium's messages and exception types."""
    n = 5
    venv, twin = rkhs.make_vec("cartpole", n), rkhs.make_vec("cartpole", n)
    venv.reset(seed=10)
    twin.reset(seed=10)
    rng = np.random.default_rng(1)
    # Step until some copy's episode has ended (its autoreset pending), like a training loop.
    for _ in range(200):
        actions = rng.integers(0, 2, size=n)
        obs, _, term, trunc, _ = venv.step(actions)
        twin_obs, *_ = twin.step(actions)
        if (term | trunc).any() and not (term | trunc).all():
            break
    assert np.array_equal(obs, twin_obs)
    ended = term | trunc
    assert ended.any() and not ended.all()
    mask = np.zeros(n, dtype=bool)
    mask[[0, 3]] = True
    options = {"reset_mask": mask}
    obs_m, info = venv.reset(seed=[100, 101, 102, 103, 104], options=options)
    assert set(options) == {"reset_mask"}  # the caller's dict is not modified
    assert info == {}
    for i in range(n):
        if mask[i]:
            fresh, _ = rkhs.make("cartpole").reset(seed=100 + i)
            assert np.array_equal(obs_m[i], fresh)
        else:
            assert np.array_equal(obs_m[i], obs[i])  # the last observation, untouched
    # Stepping on: the masked-out copies are the twin's bit for bit (their pending autoresets
    # included), the reset ones fresh environments from their seeds.
    singles = {i: rkhs.make("cartpole") for i in range(n) if mask[i]}
    for i, e in singles.items():
        e.reset(seed=100 + i)
    done = {i: False for i in singles}
    for _ in range(30):
        actions = rng.integers(0, 2, size=n)
        obs_v, r_v, te_v, tr_v, _ = venv.step(actions)
        obs_t, r_t, te_t, tr_t, _ = twin.step(actions)
        keep = ~mask
        assert np.array_equal(obs_v[keep], obs_t[keep]) and np.array_equal(r_v[keep], r_t[keep])
        assert np.array_equal(te_v[keep], te_t[keep]) and np.array_equal(tr_v[keep], tr_t[keep])
        for i, e in singles.items():
            if done[i]:
                continue
            o, r, te, tr, _ = e.step(int(actions[i]))
            assert np.array_equal(obs_v[i], o) and r_v[i] == r and te_v[i] == te
            done[i] = te or tr
    # An int seed: copy i gets seed + i, as in a full reset.
    obs_i, _ = venv.reset(seed=7, options={"reset_mask": np.array([False, True, False, False,
                                                                   False])})
    assert np.array_equal(obs_i[1], rkhs.make("cartpole").reset(seed=8)[0])
    # With the other options: they apply to the reset copies.
    obs_b, _ = venv.reset(seed=3, options={"reset_mask": mask, "low": 0.01, "high": 0.02})
    assert ((obs_b[mask] >= 0.01) & (obs_b[mask] <= 0.02)).all()
    # Gymnasium's validation, messages and exception types.
    with pytest.raises(TypeError, match=r"must be a numpy array, got <class 'list'>"):
        venv.reset(options={"reset_mask": [True] * n})
    with pytest.raises(ValueError, match=re.escape("must have shape `(5,)`, got (1,)")):
        venv.reset(options={"reset_mask": np.array([True])})
    with pytest.raises(ValueError, match=re.escape("must have shape `(5,)`, got (1, 5)")):
        venv.reset(options={"reset_mask": np.array([[True] * n])})
    with pytest.raises(TypeError, match=re.escape("must have `dtype=np.bool_`, got int64")):
        venv.reset(options={"reset_mask": np.array([1, 1, 0, 0, 0])})
    with pytest.raises(ValueError, match=re.escape(
            "must contain a boolean array with at least one True value, got "
            "reset_mask=[False False False False False]")):
        venv.reset(options={"reset_mask": np.zeros(n, dtype=bool)})
    with pytest.raises(rkhs.Error, match="unknown reset option"):
        venv.reset(options={"reset_mask": mask, "lo": 0.0})
    # Before the first reset a partial mask is refused (an all-True one is a full reset).
    fresh_vec = rkhs.make_vec("cartpole", n)
    with pytest.raises(rkhs.Error, match="before the first reset"):
        fresh_vec.reset(seed=0, options={"reset_mask": mask})
    full, _ = fresh_vec.reset(seed=0, options={"reset_mask": np.ones(n, dtype=bool)})
    assert np.array_equal(full, rkhs.make_vec("cartpole", n).reset(seed=0)[0])
    # Unseeded first reset through an all-True mask: the drawn seeds with their "_seed" mask.
    _, info = rkhs.make_vec("cartpole", 3).reset(options={"reset_mask": np.ones(3, dtype=bool)})
    assert info["seed"].shape == (3,) and info["_seed"].all()


def test_spaces():
    d = rkhs.Discrete(3, seed=0)
    s = [d.sample() for _ in range(50)]
    assert all(d.contains(x) for x in s) and set(int(x) for x in s) == {0, 1, 2}
    assert not d.contains(3) and not d.contains(1.0) and not d.contains(True)
    b = rkhs.Box(-1.0, 1.0, shape=(2,), seed=0)
    x = b.sample()
    assert x.dtype == np.float32 and b.contains(x) and not b.contains(np.array([2.0, 0.0], np.float32))
    inf = rkhs.Box(np.array([-np.inf, 0.0]), np.array([np.inf, np.inf]))
    assert inf.contains(inf.sample())


def test_spaces_follow_gymnasium_signatures():
    """seed() returns the seed (an int; drawn from the OS's entropy when None), sample takes
    Gymnasium's mask= / probability=, a Box refuses both, a Generator may be passed as seed."""
    d = rkhs.Discrete(4)
    assert d.seed(7) == 7 and isinstance(d.seed(7), int)
    first = [int(d.sample()) for _ in range(20)]
    d.seed(7)
    assert [int(d.sample()) for _ in range(20)] == first
    drawn = d.seed()
    assert isinstance(drawn, int) and drawn >= 0
    replay = [int(d.sample()) for _ in range(10)]
    d.seed(drawn)
    assert [int(d.sample()) for _ in range(10)] == replay  # the returned seed reproduces
    # mask: uniform over the allowed values; none allowed gives start.
    mask = np.array([0, 1, 0, 1], np.int8)
    assert {int(d.sample(mask=mask)) for _ in range(100)} == {1, 3}
    assert int(rkhs.Discrete(3, start=5).sample(mask=np.zeros(3, np.int8))) == 5
    # probability: a point mass is always drawn; frequencies follow the vector (4,000 draws of
    # p = 0.7: standard error 0.007, so 0.03 is > 4 standard errors).
    assert all(int(d.sample(probability=np.array([0.0, 0.0, 1.0, 0.0]))) == 2 for _ in range(20))
    p = np.array([0.7, 0.1, 0.1, 0.1])
    freq = np.mean([int(d.sample(probability=p)) == 0 for _ in range(4000)])
    assert abs(freq - 0.7) < 0.03
    for bad, exc in [(np.array([1, 0, 1], np.int8), ValueError), (np.array([1, 0, 1, 1]), TypeError),
                     (np.array([1, 2, 0, 0], np.int8), ValueError), ([1, 0, 0, 0], TypeError)]:
        with pytest.raises(exc, match="mask"):
            d.sample(mask=bad)
    with pytest.raises(ValueError, match="sum to 1"):
        d.sample(probability=np.array([0.5, 0.1, 0.1, 0.1]))
    with pytest.raises(ValueError, match="not both"):
        d.sample(mask=mask, probability=p)
    with pytest.raises(ValueError, match="no mask"):
        rkhs.Box(-1.0, 1.0, shape=(2,)).sample(mask=np.ones(2, np.int8))
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises((TypeError, ValueError), match="seed"):
            d.seed(bad)
    # A Generator as seed is used as it is.
    g1, g2 = np.random.default_rng(3), np.random.default_rng(3)
    assert int(rkhs.Discrete(10, seed=g1).sample()) == int(g2.integers(10))
    md = rkhs.MultiDiscrete([2, 3], seed=0)
    for _ in range(20):
        x = md.sample(mask=(np.array([0, 1], np.int8), np.array([1, 0, 0], np.int8)))
        assert list(x) == [1, 0]


def test_vector_env_refuses_non_integer_actions_and_bad_seeds():
    """Hardening, items 9, 16, 19: no action is cut to an int, no seed wraps, and errors name the
    argument instead of being pybind11 cast errors."""
    venv = rkhs.make_vec("cartpole", 4)
    venv.reset(seed=0)
    with pytest.raises(rkhs.Error, match=r"actions\[0\] = 0.5: a float is not an integer"):
        venv.step([0.5, 1.7, 0, 0])
    with pytest.raises(rkhs.Error, match=r"actions\[1\] = -0.5: a float is not an integer"):
        venv.step([0, -0.5, 0, 0])
    with pytest.raises(rkhs.Error, match=r"actions\[2\] = 1099511627776: must be in \[0, 2\)"):
        venv.step(np.array([0, 1, 2**40, 0]))
    with pytest.raises(rkhs.Error, match=r"actions\[0\] = 0.0: a float is not an integer"):
        venv.step(np.array([0.0, 1.0, 1.0, 0.0]))  # whole floats too: contains(1.0) is False
    with pytest.raises(rkhs.Error, match=r"seed = -1: must be an integer in \[0, "):
        venv.reset(seed=-1)
    with pytest.raises(rkhs.Error, match=r"seed = 18446744073709551614: environment i gets seed \+ i"):
        venv.reset(seed=2**64 - 2)
    with pytest.raises(rkhs.Error, match=r"seed\[1\] = -3"):
        venv.reset(seed=[0, -3, 1, 2])
    venv.reset(seed=2**64 - 4)  # the largest that does not wrap
    with pytest.raises(rkhs.Error, match=r"seed = -1"):
        rkhs.make("cartpole").reset(seed=-1)


def test_env_options_refuse_a_string_for_a_number():
    """Hardening, item 18: one type rule for Python and TOML."""
    with pytest.raises(rkhs.Error, match=r"max_episode_steps = '4': expected an integer"):
        rkhs.make("cartpole", max_episode_steps="4")


@pytest.mark.parametrize("name", ["cartpole", "acrobot"])
def test_box2d_from_a_huge_state_terminates(name):
    """Hardening, item 10: the Box2D twin returned NaN forever with terminated = False."""
    env = rkhs.make(name, backend="box2d")
    env.reset(seed=0)
    env.set_state(np.array([1e308, 0.0, 0.0, 0.0]))
    terminated = False
    for _ in range(3):
        _, _, terminated, _, _ = env.step(0)
        if terminated:
            break
    assert terminated


def test_box2d_vector_copies_are_bounded_by_memory():
    """Hardening, item 7: 10**6 Box2D copies grew to 14.6 GB before failing."""
    with pytest.raises(rkhs.Error, match=r"num_envs = 1000000: must be in \[1, 65536\] with backend 'box2d'"):
        rkhs.make_vec("cartpole", 10**6, backend="box2d")


def test_actions_are_never_silently_coerced():
    """Floats (whole or not) and bools are refused naming the action, as Discrete.contains
    refuses them (Gymnasium's rule: Python ints and integer NumPy scalars / 0-d arrays only);
    integers of any kind (Python, NumPy scalars, integer arrays of any width) step as the same
    int does."""
    env = rkhs.make("cartpole")
    env.reset(seed=0)
    for bad, message in [(True, r"action = True: a bool is not an integer"),
                         (np.bool_(False), r"action = False: a bool is not an integer"),
                         (0.7, r"action = 0.7: a float is not an integer"),
                         (np.float32(0.7), r"action = 0.7: a float is not an integer"),
                         (1.0, r"action = 1.0: a float is not an integer"),
                         (np.float32(1.0), r"action = 1.0: a float is not an integer"),
                         (np.float64(0.0), r"action = 0.0: a float is not an integer"),
                         (np.array(1.0), r"action = 1.0: a float is not an integer"),
                         ("1", r"action = '1': expected an integer"),
                         ([1], r"action = \[1\]: expected an integer")]:
        assert not env.action_space.contains(bad), repr(bad)
        with pytest.raises(rkhs.Error, match=message):
            env.step(bad)
    venv = rkhs.make_vec("cartpole", 2)
    venv.reset(seed=0)
    for bad, message in [([0.7, 1.9], r"actions\[0\] = 0.7: a float is not an integer"),
                         ([1.0, 0.0], r"actions\[0\] = 1.0: a float is not an integer"),
                         ([1, 0.0], r"actions\[1\] = 0.0: a float is not an integer"),
                         (np.array([0, 1], dtype=np.float32),
                          r"actions\[0\] = 0.0: a float is not an integer"),
                         (True, r"actions = True: a bool is not an integer"),
                         ([True, False], r"actions\[0\] = True: a bool is not an integer"),
                         ([0, True], r"actions\[1\] = True: a bool is not an integer"),
                         (np.array([True, False]), r"actions: booleans are not integers")]:
        assert not venv.action_space.contains(bad), repr(bad)
        with pytest.raises(rkhs.Error, match=message):
            venv.step(bad)
    # What is accepted steps exactly as the plain int: each kind on a clone of the same state.
    for good in [1, np.int64(1), np.uint8(1), np.array(1)]:
        assert env.action_space.contains(good), repr(good)
        a, b = env.clone(), env.clone()
        assert np.array_equal(a.step(good)[0], b.step(1)[0]), repr(good)
    for good in [np.array([0, 1], dtype=np.int32), np.array([0, 1], dtype=np.uint8), [0, 1]]:
        twin = rkhs.make_vec("cartpole", 2)
        twin.reset(seed=0)
        ref = rkhs.make_vec("cartpole", 2)
        ref.reset(seed=0)
        assert np.array_equal(twin.step(good)[0], ref.step([0, 1])[0]), repr(good)


def test_an_unseeded_first_reset_draws_its_seed_from_the_os_and_reports_it():
    """As Gymnasium: a never-seeded environment's reset() seeds it from entropy (not with 0),
    info["seed"] is the seed drawn (reset(seed=info["seed"]) replays it), later resets go on with
    that generator and report nothing."""
    first, second = rkhs.make("cartpole"), rkhs.make("cartpole")
    a, info_a = first.reset()
    b, info_b = second.reset()
    assert isinstance(info_a["seed"], int) and info_a["seed"] != info_b["seed"]
    assert not np.array_equal(a, b)
    assert not np.array_equal(a, rkhs.make("cartpole").reset(seed=0)[0])
    replay = rkhs.make("cartpole")
    assert np.array_equal(replay.reset(seed=info_a["seed"])[0], a)
    next_a, info = first.reset()
    assert info == {} and np.array_equal(next_a, replay.reset()[0])
    assert rkhs.make("cartpole").reset(seed=3)[1] == {}
    # A clone of a never-seeded environment draws its own seed.
    fresh = rkhs.make("acrobot")
    assert not np.array_equal(fresh.clone().reset()[0], fresh.clone().reset()[0])

    venv = rkhs.make_vec("cartpole", 3)
    obs, info = venv.reset()
    seeds = info["seed"]
    assert seeds.shape == (3,) and seeds.dtype == np.uint64 and len(set(seeds.tolist())) == 3
    assert all(not np.array_equal(obs[i], obs[j]) for i in range(3) for j in range(i))
    again = rkhs.make_vec("cartpole", 3)
    assert np.array_equal(again.reset(seed=list(seeds))[0], obs)
    assert venv.reset()[1] == {}


def test_rgb_array_rendering_draws_gymnasiums_layout():
    """render_mode='rgb_array': an (H, W, 3) uint8 picture of the current state, CartPole's cart
    at 125 px per metre from the centre column (600 / (2 x 2.4)), Acrobot's pivot at the
    centre; render_fps as Gymnasium's metadata."""
    env = rkhs.make("cartpole", render_mode="rgb_array")
    assert env.render_mode == "rgb_array"
    assert env.metadata["render_fps"] == 50
    assert "rgb_array" in env.metadata["render_modes"]
    env.reset(seed=0)
    env.set_state(np.array([1.2, 0.0, 0.0, 0.0]))
    img = env.render()
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8
    assert tuple(img[290, 430]) == (0, 0, 0)  # the cart, centred at column 450
    assert tuple(img[290, 300]) == (255, 255, 255)
    assert tuple(img[249, 450]) == (202, 152, 101)  # the upright pole
    ac = rkhs.make("acrobot", render_mode="rgb_array")
    assert ac.metadata["render_fps"] == 15
    ac.reset(seed=1)
    ac.set_state(np.zeros(4))
    pic = ac.render()
    assert pic.shape == (500, 500, 3)
    assert tuple(pic[250, 250]) == (204, 204, 0)  # the pivot
    assert tuple(pic[300, 250]) == (0, 204, 204)  # link 1 hanging down
    assert rkhs.make("cartpole").render() is None
    with pytest.raises(rkhs.Error, match="render_mode"):
        rkhs.make("bandit", render_mode="rgb_array")
    with pytest.raises(rkhs.Error, match="render_mode"):
        rkhs.make("cartpole", render_mode="human")
