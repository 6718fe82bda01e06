"""An environment checker that does what Gymnasium's ``check_env`` does (Gymnasium is not
installable here): the spaces, reset's and step's signatures and return types, observation
dtypes and bounds, seeding determinism, and the termination / truncation flags.

``check_env(env)`` raises ``AssertionError`` naming the first failed check and returns the list
of warnings (checks that passed with a remark)."""
import inspect

import numpy as np

from . import spaces as _spaces


def _check_obs(obs, space, where):
    assert isinstance(obs, np.ndarray), f"{where}: the observation is a {type(obs).__name__}, not a numpy array"
    assert obs.dtype == space.dtype, f"{where}: observation dtype {obs.dtype} != observation_space.dtype {space.dtype}"
    assert obs.shape == space.shape, f"{where}: observation shape {obs.shape} != observation_space.shape {space.shape}"
    assert space.contains(obs), f"{where}: the observation {obs} is outside observation_space"


def _check_step_result(result, env, where):
    assert isinstance(result, tuple) and len(result) == 5, \
        f"{where}: step must return (obs, reward, terminated, truncated, info), got {type(result).__name__} of length {len(result) if isinstance(result, tuple) else '?'}"
    obs, reward, terminated, truncated, info = result
    _check_obs(obs, env.observation_space, where)
    assert isinstance(reward, (float, int, np.floating, np.integer)) and not isinstance(reward, (bool, np.bool_)), \
        f"{where}: reward is a {type(reward).__name__}, expected a number"
    assert np.isfinite(reward), f"{where}: reward {reward} is not finite"
    assert isinstance(terminated, (bool, np.bool_)), f"{where}: terminated is a {type(terminated).__name__}, expected bool"
    assert isinstance(truncated, (bool, np.bool_)), f"{where}: truncated is a {type(truncated).__name__}, expected bool"
    assert isinstance(info, dict), f"{where}: info is a {type(info).__name__}, expected dict"
    return obs, float(reward), bool(terminated), bool(truncated)


def _signature_params(fn):
    """Parameter names of fn, or None when Python cannot introspect it (compiled methods)."""
    try:
        return set(inspect.signature(fn).parameters)
    except (TypeError, ValueError):
        pass
    doc = getattr(fn, "__doc__", "") or ""
    first = doc.splitlines()[0] if doc else ""
    if "(" in first:  # pybind11's "reset(self, *, seed: ... = None, options: ... = None) -> tuple"
        inner = first[first.index("(") + 1:first.rindex(")")] if ")" in first else ""
        return {p.split(":")[0].split("=")[0].strip() for p in inner.split(",") if p.strip()}
    return None


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    trace = [obs.copy()]
    for a in actions:
        obs, r, te, tr, _ = env.step(a)
        trace.append((obs.copy(), r, te, tr))
        if te or tr:
            break
    return trace


def _same(a, b):
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif not (np.array_equal(x[0], y[0]) and x[1:] == y[1:]):
            return False
    return True


def check_env(env, steps=2000, seed=0):
    """Checks `env` (an rkhs.Env or any object with the Gymnasium API) and returns warnings."""
    warnings = []
    # ---- spaces ----
    assert hasattr(env, "action_space"), "the environment has no action_space"
    assert hasattr(env, "observation_space"), "the environment has no observation_space"
    act, obs_space = env.action_space, env.observation_space
    assert isinstance(act, _spaces.Space), f"action_space is a {type(act).__name__}, not a space"
    assert isinstance(obs_space, _spaces.Space), f"observation_space is a {type(obs_space).__name__}, not a space"
    assert isinstance(act, _spaces.Discrete), "action_space: only Discrete actions are supported"
    assert act.n >= 1, "action_space.n must be >= 1"
    if isinstance(obs_space, _spaces.Box):
        assert obs_space.low.shape == obs_space.shape == obs_space.high.shape, "observation_space: bound shapes differ"
        assert np.all(obs_space.low <= obs_space.high), "observation_space: low > high"
        assert obs_space.dtype in (np.float32, np.float64), f"observation_space.dtype {obs_space.dtype}: expected float32 or float64"
        if obs_space.dtype != np.float32:
            warnings.append(f"observation_space.dtype is {obs_space.dtype} (Gymnasium's classic-control envs use float32)")
    # the spaces' own sampling is seedable and consistent
    act.seed(seed)
    a1 = [act.sample() for _ in range(20)]
    act.seed(seed)
    a2 = [act.sample() for _ in range(20)]
    assert a1 == a2, "action_space.sample() is not deterministic under seed()"
    assert all(act.contains(a) for a in a1), "action_space.sample() left the space"
    assert not act.contains(int(act.n)) and not act.contains(-1), "action_space.contains accepts out-of-range actions"
    obs_space.seed(seed)
    assert obs_space.contains(obs_space.sample()), "observation_space.sample() left the space"

    # ---- reset ----
    params = _signature_params(env.reset)
    if params is None:
        warnings.append("reset's signature cannot be introspected; checked by calling it")
    else:
        assert "seed" in params, "reset must take a `seed` keyword"
        assert "options" in params, "reset must take an `options` keyword"
    result = env.reset(seed=seed, options=None)
    assert isinstance(result, tuple) and len(result) == 2, "reset must return (obs, info)"
    obs0, info = result
    _check_obs(obs0, obs_space, "reset")
    assert isinstance(info, dict), f"reset: info is a {type(info).__name__}, expected dict"
    obs0b, _ = env.reset(seed=seed)
    assert np.array_equal(obs0, obs0b), "reset(seed=s) twice gave different observations"
    obs_next, _ = env.reset()
    _check_obs(obs_next, obs_space, "reset()")
    # reset() after reset(seed) continues the seeded generator: the same in a second run
    env.reset(seed=seed)
    again, _ = env.reset()
    assert np.array_equal(obs_next, again), "reset() after reset(seed=s) is not deterministic"
    others = [env.reset(seed=seed + k)[0] for k in range(1, 6)]
    if all(np.array_equal(o, obs0) for o in others):
        warnings.append("reset gives the same observation for every seed (a deterministic start)")

    # ---- step ----
    env.reset(seed=seed)
    act.seed(seed + 1)
    actions = []
    ended = terminal = False
    for t in range(steps):
        a = act.sample()
        actions.append(a)
        _, _, te, tr = _check_step_result(env.step(a), env, f"step {t}")
        if te or tr:
            ended, terminal = True, te
            break
    if not ended:
        warnings.append(f"no episode ended within {steps} steps")
    elif terminal:
        # stepping past a terminal state is refused (Gymnasium warns; rkhs raises rkhs.Error)
        try:
            env.step(act.sample())
        except ValueError:
            pass
        else:
            warnings.append("step after a terminal state was accepted")
    for bad in (-1, int(act.n)):
        env.reset(seed=seed)
        try:
            env.step(bad)
        except ValueError:
            pass
        else:
            raise AssertionError(f"step({bad}) outside the action space was accepted")
    # python ints and numpy integers are both accepted
    env.reset(seed=seed)
    _check_step_result(env.step(np.int64(0)), env, "step(np.int64(0))")

    # ---- determinism: the same seed and actions give the same trajectory ----
    t1 = _rollout(env, seed, actions)
    t2 = _rollout(env, seed, actions)
    assert _same(t1, t2), "the same seed and actions gave different trajectories"
    if hasattr(env, "clone"):
        t3 = _rollout(env.clone(), seed, actions)
        assert _same(t1, t3), "a clone with the same seed and actions gave another trajectory"
    spec = getattr(env, "spec", None)
    if isinstance(spec, dict) and spec.get("max_episode_steps"):
        limit = int(spec["max_episode_steps"])
        # a truncation, if it happens, happens exactly at the limit
        env.reset(seed=seed)
        for t in range(1, limit + 1):
            _, _, te, tr, _ = env.step(0)
            if te:
                break
            if tr:
                assert t == limit, f"truncated at step {t}, the time limit is {limit}"
                break
    return warnings
