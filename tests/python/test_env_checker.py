"""rkhs.check_env against environments written as Gymnasium users write them: its split between
errors (raised) and warnings (returned and emitted as UserWarning) follows Gymnasium's
check_env and passive checker; an environment that refuses an invalid action by raising (an
`assert`, as Gymnasium's CartPole does) passes; spaces are duck-typed (Gymnasium's classes or
any object with their attributes); the time-limit check reads env.spec as an rkhs.EnvSpec or
any object with max_episode_steps."""
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import rkhs


# ---- stand-ins for gymnasium.spaces.Discrete / Box (Gymnasium is not installed here): the
# ---- attributes and the contains / sample / seed semantics of Gymnasium 1.x, not rkhs classes.

class GymDiscrete:
    def __init__(self, n, start=0):
        self.n, self.start = np.int64(n), np.int64(start)
        self.shape, self.dtype = (), np.dtype(np.int64)
        self.np_random = np.random.default_rng()

    def seed(self, seed=None):
        self.np_random = np.random.default_rng(seed)
        return seed

    def sample(self, mask=None, probability=None):
        return np.int64(self.start + self.np_random.integers(self.n))

    def contains(self, x):
        if isinstance(x, int):
            value = x
        elif isinstance(x, (np.generic, np.ndarray)) and np.issubdtype(x.dtype, np.integer) \
                and x.shape == ():
            value = int(x)
        else:
            return False
        return int(self.start) <= value < int(self.start + self.n)

    def __contains__(self, x):
        return self.contains(x)


class GymBox:
    def __init__(self, low, high, dtype=np.float32):
        self.dtype = np.dtype(dtype)
        self.low, self.high = np.asarray(low, self.dtype), np.asarray(high, self.dtype)
        self.shape = self.low.shape
        self.np_random = np.random.default_rng()

    def seed(self, seed=None):
        self.np_random = np.random.default_rng(seed)
        return seed

    def sample(self, mask=None, probability=None):
        lo = np.where(np.isfinite(self.low), self.low, -1.0)
        hi = np.where(np.isfinite(self.high), self.high, 1.0)
        return self.np_random.uniform(lo, hi).astype(self.dtype)

    def contains(self, x):
        if not isinstance(x, np.ndarray):
            x = np.asarray(x, dtype=self.dtype)
        return bool(np.can_cast(x.dtype, self.dtype) and x.shape == self.shape
                    and np.all(x >= self.low) and np.all(x <= self.high))

    def __contains__(self, x):
        return self.contains(x)


class GymStyleCartPole:
    """CartPole as a Gymnasium user writes an environment: Gymnasium-style spaces, and
    `assert self.action_space.contains(action)` in step, as Gymnasium's CartPole does (the
    dynamics are rkhs's)."""

    def __init__(self, spaces="gym"):
        self.inner = rkhs.make("cartpole")
        box = self.inner.observation_space
        if spaces == "gym":
            self.action_space = GymDiscrete(2)
            self.observation_space = GymBox(box.low, box.high)
        else:
            self.action_space = rkhs.Discrete(2)
            self.observation_space = box
        self.spec = None

    def reset(self, *, seed=None, options=None):
        return self.inner.reset(seed=seed)

    def step(self, action):
        assert self.action_space.contains(action), f"{action!r} ({type(action)}) invalid"
        return self.inner.step(int(action))


def check(env, **kwargs):
    """check_env's returned remarks, each also emitted as a UserWarning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        remarks = rkhs.check_env(env, **kwargs)
    emitted = [str(w.message) for w in caught if issubclass(w.category, UserWarning)]
    assert emitted == remarks
    return remarks


def test_an_environment_that_asserts_on_an_invalid_action_passes():
    """Raising (here AssertionError) is a way to refuse step(-1) and step(n)."""
    for spaces in ("rkhs", "gym"):
        assert check(GymStyleCartPole(spaces)) == [], spaces


def test_gymnasium_style_spaces_are_duck_typed_and_others_say_what_is_needed():
    env = GymStyleCartPole("gym")
    assert check(env) == []

    class NoSpace(GymStyleCartPole):
        def __init__(self):
            super().__init__("gym")
            self.action_space = [0, 1]

    with pytest.raises(TypeError, match=r"action_space is a list: expected a Discrete space "
                                        r"\(rkhs.Discrete, gymnasium.spaces.Discrete or an "
                                        r"object with n, sample\(\), contains\(\) and seed\(\)\)"):
        rkhs.check_env(NoSpace())

    class BoxActions(GymStyleCartPole):
        def __init__(self):
            super().__init__("gym")
            self.action_space = GymBox(np.array([-1.0]), np.array([1.0]))

    with pytest.raises(TypeError, match="action_space is a GymBox: only Discrete action spaces"):
        rkhs.check_env(BoxActions())

    class NoObsSpace(GymStyleCartPole):
        def __init__(self):
            super().__init__("gym")
            self.observation_space = "Box(4)"

    with pytest.raises(TypeError, match=r"observation_space is a str: expected a space \("
                                        r"rkhs.Box, gymnasium.spaces.Box or an object with "
                                        r"shape, dtype, sample\(\), contains\(\) and seed\(\)\)"):
        rkhs.check_env(NoObsSpace())


class Float64Observations(GymStyleCartPole):
    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        return obs.astype(np.float64), info

    def step(self, action):
        obs, *rest = super().step(action)
        return (obs.astype(np.float64), *rest)


def test_gymnasiums_warnings_are_warnings_and_its_errors_errors():
    """A float64 observation of a float32 Box, a non-bool flag, an infinite reward and a Box with
    low == high are Gymnasium's passive checker's warnings; a reset that does not return
    (obs, info), an info that is not a dict, an observation outside the space at reset and a
    seeded reset that does not repeat are its errors."""
    remarks = check(Float64Observations("rkhs"))
    assert any("dtype float64" in r and "float32" in r for r in remarks), remarks
    assert len(remarks) == 2  # reset's and step's

    class OddFlags(GymStyleCartPole):
        def step(self, action):
            obs, reward, terminated, truncated, info = super().step(action)
            return obs, float("inf"), int(terminated), truncated, info

    remarks = check(OddFlags())
    assert any("terminated" in r and "int" in r for r in remarks), remarks
    assert any("reward inf" in r for r in remarks), remarks

    class FlatBox(GymStyleCartPole):
        def __init__(self):
            super().__init__("gym")
            high = np.array([np.inf] * 4, np.float32)
            low = -high
            low[1] = high[1] = 0.0
            self.observation_space = GymBox(low, high)

        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed)
            obs = obs.copy()
            obs[1] = 0.0
            return obs, info

        def step(self, action):
            obs, *rest = super().step(action)
            obs = obs.copy()
            obs[1] = 0.0
            return (obs, *rest)

    assert any("low and high are equal" in r for r in check(FlatBox()))

    class ObsOnly(GymStyleCartPole):
        def reset(self, *, seed=None, options=None):
            return super().reset(seed=seed)[0]

    with pytest.raises(AssertionError, match=r"reset must return \(obs, info\)"):
        rkhs.check_env(ObsOnly())

    class ListInfo(GymStyleCartPole):
        def step(self, action):
            return (*super().step(action)[:4], [])

    with pytest.raises(AssertionError, match="info is a list, expected dict"):
        rkhs.check_env(ListInfo())

    class OutOfBounds(GymStyleCartPole):
        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed)
            return obs + np.float32(10.0), info

    with pytest.raises(AssertionError, match="reset: the observation .* is outside observation_space"):
        rkhs.check_env(OutOfBounds())

    class Unseeded(GymStyleCartPole):
        def reset(self, *, seed=None, options=None):
            return super().reset(seed=None)

    with pytest.raises(AssertionError, match=r"reset\(seed=s\) twice gave different observations"):
        rkhs.check_env(Unseeded())


class Corridor:
    """x in [0, 200]: action 1 moves right, 0 stays; terminated at x >= 100 (never within the
    time limits used here); the start x0 ~ U[0, 1) from the reset seed. Truncation is the
    environment's own, `truncate_at` steps after a reset (None: never), while its spec says
    max_episode_steps = `limit`."""

    def __init__(self, limit=20, truncate_at=20, spec="EnvSpec"):
        self.action_space = rkhs.Discrete(2)
        self.observation_space = rkhs.Box(0.0, 200.0, shape=(1,))
        self.spec = (rkhs.EnvSpec(id="Corridor-v0", max_episode_steps=limit) if spec == "EnvSpec"
                     else SimpleNamespace(id="Corridor-v0", max_episode_steps=limit))
        self.truncate_at = truncate_at
        self.rng = np.random.default_rng(0)

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.x, self.t = float(self.rng.random()), 0
        return np.array([self.x], np.float32), {}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r}")
        self.x += float(action)
        self.t += 1
        truncated = self.truncate_at is not None and self.t >= self.truncate_at
        return np.array([self.x], np.float32), 1.0, self.x >= 100.0, truncated, {}


def test_the_time_limit_check_reads_an_envspec_and_any_spec_object():
    for spec in ("EnvSpec", "namespace"):
        assert check(Corridor(spec=spec)) == [], spec
        with pytest.raises(AssertionError, match="truncated at step 19, the time limit is 20"):
            rkhs.check_env(Corridor(truncate_at=19, spec=spec))
        with pytest.raises(AssertionError, match="not truncated at step 20, the time limit"):
            rkhs.check_env(Corridor(truncate_at=21, spec=spec))
        with pytest.raises(AssertionError, match="not truncated at step 20, the time limit"):
            rkhs.check_env(Corridor(truncate_at=None, spec=spec))
    # No limit in the spec: nothing to check.
    assert check(Corridor(limit=None, truncate_at=None), steps=50) == \
        ["no episode ended within 50 steps"]


def test_the_time_limit_check_runs_on_rkhs_environments():
    """An rkhs environment's spec (an rkhs.EnvSpec, not a dict) is read: a wrapper that hides
    the truncation is caught."""
    class HidesTruncation:
        def __init__(self):
            self.inner = rkhs.make("acrobot", max_episode_steps=30)
            self.action_space, self.observation_space = (self.inner.action_space,
                                                         self.inner.observation_space)
            self.spec = self.inner.spec

        def reset(self, *, seed=None, options=None):
            return self.inner.reset(seed=seed, options=options)

        def step(self, action):
            obs, r, te, tr, info = self.inner.step(action)
            if tr:
                self.inner.reset()
            return obs, r, te, False, info

    assert isinstance(HidesTruncation().spec, rkhs.EnvSpec)
    with pytest.raises(AssertionError, match="not truncated at step 30, the time limit is 30"):
        rkhs.check_env(HidesTruncation())
