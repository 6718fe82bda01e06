"""The toolkit's environments as real ``gymnasium.Env`` subclasses, registered with Gymnasium.

Importing this module needs ``gymnasium`` (not a dependency of the toolkit; ``import rkhs`` never
imports it). On import it registers, in Gymnasium's registry, every environment of
:func:`rkhs.make` under its id (``rkhs/CartPole-v1``, ``rkhs/Acrobot-v1``, ``rkhs/Bandit-v0``),
so that::

    import gymnasium as gym, rkhs.gym
    env = gym.make("rkhs/CartPole-v1", backend="box2d", render_mode="rgb_array")

returns a :class:`GymnasiumEnv` (wrapped as Gymnasium wraps its own environments: the time limit
of the registered ``max_episode_steps``, the order enforcer, the passive checker), whose
``action_space`` and ``observation_space`` are ``gymnasium.spaces`` built from the toolkit's
(``Discrete(n)``; ``Box`` with the same bounds and dtype). ``reset``, ``step`` and ``render`` are
those of the wrapped :func:`rkhs.make` environment (the same trajectories, bit for bit); every
keyword of ``gym.make`` beyond ``render_mode`` (``backend``, the physics constants that
``rkhs env info`` lists) goes to :func:`rkhs.make`. ``reset(seed=...)`` also seeds the Gymnasium
side's ``np_random`` (``gymnasium.Env.reset``), which the toolkit's dynamics do not draw from.
"""
import gymnasium
import numpy as np
from gymnasium import spaces as _gym_spaces

import rkhs

__all__ = ["GymnasiumEnv", "register_environments", "ids"]


def _gym_space(space):
    """The gymnasium.spaces twin of a toolkit space (Discrete or Box)."""
    if isinstance(space, rkhs.Discrete):
        return _gym_spaces.Discrete(int(space.n), start=int(getattr(space, "start", 0)))
    if isinstance(space, rkhs.Box):
        return _gym_spaces.Box(low=np.asarray(space.low), high=np.asarray(space.high),
                               shape=tuple(space.shape), dtype=space.dtype)
    raise TypeError(f"rkhs.gym: no gymnasium space for {type(space).__name__}")


class GymnasiumEnv(gymnasium.Env):
    """One :func:`rkhs.make` environment behind ``gymnasium.Env`` (module comment)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, name, render_mode=None, **kwargs):
        if render_mode is not None:
            kwargs["render_mode"] = render_mode
        self._env = rkhs.make(name, **kwargs)
        self.render_mode = render_mode
        self.metadata = dict(self._env.metadata)
        self.action_space = _gym_space(self._env.action_space)
        self.observation_space = _gym_space(self._env.observation_space)

    @property
    def unwrapped_rkhs(self):
        """The wrapped :func:`rkhs.make` environment."""
        return self._env

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._env.reset(seed=seed, options=options)

    def step(self, action):
        return self._env.step(action)

    def render(self):
        return self._env.render()

    def close(self):
        self._env.close()


def ids():
    """The Gymnasium ids this module registers, in registry order."""
    return [rkhs.make(name).spec.id for name in _names()]


def _names():
    # The registry's environments by their make() names (rkhs.env_names: the C++ registry).
    return list(rkhs.env_names())


def register_environments():
    """Registers every toolkit environment under its id (idempotent: ids already registered
    are left as they are). Returns the ids."""
    out = []
    for name in _names():
        spec = rkhs.make(name).spec
        if spec.id not in gymnasium.envs.registry:
            gymnasium.register(id=spec.id, entry_point=GymnasiumEnv, kwargs={"name": name},
                               max_episode_steps=spec.max_episode_steps,
                               reward_threshold=spec.reward_threshold)
        out.append(spec.id)
    return out


register_environments()
