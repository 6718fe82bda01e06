"""rkhs.gym: the toolkit's environments registered with Gymnasium as gymnasium.Env subclasses.

Gymnasium is not a dependency (and is not installed on the build machines): where it cannot be
imported, the test puts a minimal stand-in package on sys.path that has exactly the parts of
Gymnasium's API rkhs.gym uses (Env with reset(seed=...) seeding np_random, spaces.Discrete /
Box, register, make, envs.registry), so what is tested is rkhs.gym's side: the registered ids,
the spaces it builds, the keywords it forwards, and trajectories equal to rkhs.make's bit for bit.
With the real Gymnasium importable the same tests run against it.
"""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

STAND_IN = textwrap.dedent('''
    """A stand-in for the parts of Gymnasium's API that rkhs.gym uses (tests only)."""
    import numpy as np
    from . import spaces, envs

    class Env:
        np_random = None
        def reset(self, *, seed=None, options=None):
            if seed is not None or self.np_random is None:
                self.np_random = np.random.default_rng(seed)
        @property
        def unwrapped(self):
            return self

    class _Spec:
        def __init__(self, id, entry_point, kwargs, max_episode_steps, reward_threshold):
            self.id, self.entry_point, self.kwargs = id, entry_point, dict(kwargs or {})
            self.max_episode_steps, self.reward_threshold = max_episode_steps, reward_threshold

    def register(id, entry_point, kwargs=None, max_episode_steps=None, reward_threshold=None):
        envs.registry[id] = _Spec(id, entry_point, kwargs, max_episode_steps, reward_threshold)

    def make(id, **kwargs):
        spec = envs.registry[id]
        return spec.entry_point(**{**spec.kwargs, **kwargs})
''')
STAND_IN_SPACES = textwrap.dedent('''
    import numpy as np
    class Space: pass
    class Discrete(Space):
        def __init__(self, n, start=0):
            self.n, self.start = int(n), int(start)
    class Box(Space):
        def __init__(self, low, high, shape=None, dtype=np.float32):
            self.dtype = np.dtype(dtype)
            self.shape = tuple(shape) if shape is not None else np.shape(low)
            self.low = np.broadcast_to(np.asarray(low, self.dtype), self.shape).copy()
            self.high = np.broadcast_to(np.asarray(high, self.dtype), self.shape).copy()
''')


@pytest.fixture(scope="module")
def gym(tmp_path_factory):
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        root = tmp_path_factory.mktemp("gymnasium_stand_in")
        pkg = root / "gymnasium"
        (pkg / "envs").mkdir(parents=True)
        (pkg / "__init__.py").write_text(STAND_IN)
        (pkg / "spaces.py").write_text(STAND_IN_SPACES)
        (pkg / "envs" / "__init__.py").write_text("registry = {}\n")
        sys.path.insert(0, str(root))
    import gymnasium
    import rkhs.gym  # noqa: F401  (registers on import)
    return gymnasium


def trajectory(env, seed, steps):
    obs, _ = env.reset(seed=seed)
    out = [obs.tobytes()]
    n = env.action_space.n
    for t in range(steps):
        obs, r, te, tr, _ = env.step((3 * t + 1) % n)
        out.append((obs.tobytes(), float(r), bool(te), bool(tr)))
        if te or tr:
            obs, _ = env.reset()
            out.append(obs.tobytes())
    return out


def test_every_environment_is_registered_under_its_id(gym):
    import rkhs
    import rkhs.gym as rg
    assert rg.ids() == ["rkhs/CartPole-v1", "rkhs/Acrobot-v1", "rkhs/Bandit-v0"]
    for name, gid in zip(rkhs.env_names(), rg.ids()):
        spec = gym.envs.registry[gid]
        own = rkhs.make(name).spec
        assert spec.max_episode_steps == own.max_episode_steps
        assert spec.reward_threshold == own.reward_threshold
    assert rg.register_environments() == rg.ids()  # idempotent: nothing registered twice


@pytest.mark.parametrize("backend", ["analytic", "box2d"])
def test_gym_make_gives_a_gymnasium_env_with_gymnasium_spaces_and_the_same_trajectory(gym, backend):
    import rkhs
    import rkhs.gym as rg
    env = gym.make("rkhs/CartPole-v1", backend=backend)
    inner = env.unwrapped
    assert isinstance(inner, rg.GymnasiumEnv) and isinstance(inner, gym.Env)
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n == 2
    box = env.observation_space
    assert isinstance(box, gym.spaces.Box)
    own = rkhs.make("cartpole", backend=backend)
    np.testing.assert_array_equal(box.low, own.observation_space.low)
    np.testing.assert_array_equal(box.high, own.observation_space.high)
    assert box.dtype == own.observation_space.dtype and box.shape == (4,)
    # 600 steps: several episodes, the time limit and unseeded resets included.
    assert trajectory(env, 11, 600) == trajectory(own, 11, 600)
    assert inner.np_random is not None  # reset(seed=...) went through gymnasium.Env.reset


def test_keywords_reach_rkhs_make_render_and_close(gym):
    import rkhs
    env = gym.make("rkhs/CartPole-v1", masspole=0.2, render_mode="rgb_array")
    own = rkhs.make("CartPole-v1", masspole=0.2)
    assert trajectory(env, 3, 200) == trajectory(own, 3, 200)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    acro = gym.make("rkhs/Acrobot-v1", backend="box2d")
    assert acro.action_space.n == 3 and acro.observation_space.shape == (6,)
    with pytest.raises(rkhs.Error, match="masspole"):
        gym.make("rkhs/CartPole-v1", masspole=-1.0)
    env.close()
    with pytest.raises(rkhs.Error, match="closed"):
        env.unwrapped.unwrapped_rkhs.step(0)


def test_import_rkhs_does_not_import_gymnasium():
    out = subprocess.run([sys.executable, "-c",
                          "import sys, rkhs; print('gymnasium' in sys.modules)"],
                         capture_output=True, text=True, env=dict(os.environ), check=True)
    assert out.stdout.strip() == "False"
