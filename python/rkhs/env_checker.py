"""An environment checker that does what Gymnasium's ``check_env`` does (Gymnasium is not
needed): the spaces, reset's and step's signatures and return types, observation dtypes and
bounds, seeding determinism, the termination / truncation flags and the time limit.

``check_env(env)`` raises on an error and returns the list of warnings, each also emitted once
as a ``UserWarning``. The split follows Gymnasium's ``check_env`` and its passive checker:

* errors (``AssertionError``; ``AttributeError`` for a missing space, ``TypeError`` for a space
  that is not one or not of a kind rkhs trains on): reset or step not returning ``(obs, info)`` /
  ``(obs, reward, terminated, truncated, info)``, an ``info`` that is not a dict, reset without
  a ``seed`` or ``options`` keyword, an observation outside the space at reset, a seeded reset
  or step that does not repeat (beyond ``np.allclose``'s 1e-5), a truncation after one step,
  broken spaces (bound shapes, ``n`` < 1, sampling that is not repeatable under ``seed``), a
  clone that diverges, a truncation other than at ``spec.max_episode_steps``;
* warnings: an observation that is not an ndarray or not of the space's dtype (a float64
  observation of a float32 Box), an observation outside the space after a step, a reward that
  is not a number or not finite, flags that are not bools, a Box with low == high or low > high,
  a seed keyword whose default is not None, repeats equal only to 1e-5, an environment that
  accepts an action outside its space or a step after a terminal state (Gymnasium checks
  neither; rkhs's environments refuse both), no episode ending within ``steps``.

Differences from Gymnasium, where rkhs needs more or where Gymnasium's rule would hide the
warning: actions must come from a Discrete space (rkhs trains on nothing else); the determinism
checks run unless ``env.spec.nondeterministic`` is True (Gymnasium skips them without a spec);
and an observation's containment is judged on its values and shape, so that a float64
observation of a float32 Box is the dtype warning alone (Gymnasium's ``Box.contains`` refuses
it by its ``can_cast`` rule, which its reset check then reports as an error).

Spaces are duck-typed: rkhs's (``rkhs.Discrete`` / ``rkhs.Box``), Gymnasium's
(``gymnasium.spaces.Discrete`` / ``Box``) or any object with their attributes — a Discrete
space ``n`` (and ``start``, default 0), an observation space ``shape`` and ``dtype`` (a Box also
``low`` and ``high``), both ``sample()``, ``contains()`` and ``seed()``. Refusing an invalid
action by raising any exception (``assert action_space.contains(action)``, as Gymnasium's
CartPole does, or ``rkhs.Error``) is accepted."""
import inspect
import warnings as _warnings
from collections.abc import Mapping

import numpy as np

from . import spaces as _spaces

_SPACE_METHODS = ("sample", "contains", "seed")


def _has_methods(space):
    return all(callable(getattr(space, m, None)) for m in _SPACE_METHODS)


def _is_discrete(space):
    if isinstance(space, _spaces.Discrete):
        return True
    if isinstance(space, (_spaces.Box, _spaces.MultiDiscrete)):
        return False
    return (_has_methods(space) and hasattr(space, "n") and not hasattr(space, "nvec")
            and not hasattr(space, "low") and tuple(getattr(space, "shape", ()) or ()) == ())


def _is_box(space):
    if isinstance(space, _spaces.Box):
        return True
    return (not isinstance(space, _spaces.Space) and _has_methods(space)
            and all(hasattr(space, a) for a in ("low", "high", "shape", "dtype")))


def _is_space(space):
    if isinstance(space, _spaces.Space):
        return True
    return _has_methods(space) and hasattr(space, "shape") and hasattr(space, "dtype")


class _Remarks(list):
    """The warnings of one check: each distinct text once, also emitted as a UserWarning."""

    def add(self, text):
        if text not in self:
            self.append(text)
            _warnings.warn(text, UserWarning, stacklevel=3)


def _equivalent(a, b, exact):
    """Gymnasium's data_equivalence: same types, arrays of one shape and dtype equal (exactly, or
    to np.allclose's rtol = atol = 1e-5), dicts and sequences element by element."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equivalent(a[k], b[k], exact) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(_equivalent(x, y, exact) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        if a.shape != b.shape or a.dtype != b.dtype:
            return False
        if a.dtype == object:
            return all(_equivalent(x, y, exact) for x, y in zip(a, b))
        return bool(np.all(a == b)) if exact else bool(np.allclose(a, b, rtol=1e-5, atol=1e-5))
    return bool(a == b)


def _same(a, b, what, remarks):
    """Asserts a and b equivalent to 1e-5 (an error otherwise); a warning if not exactly equal."""
    assert _equivalent(a, b, exact=False), f"{what}: not the same"
    if not _equivalent(a, b, exact=True):
        remarks.add(f"{what}: equal to 1e-5 but not exactly")


def _within(obs, space):
    """obs in space, judged on values and shape for a Box (not on the dtype, warned apart)."""
    try:
        if space.contains(obs):
            return True
    except Exception:  # noqa: BLE001  (a space that cannot judge it: not contained)
        return False
    if _is_box(space) and isinstance(obs, np.ndarray) and obs.dtype != space.dtype \
            and np.issubdtype(obs.dtype, np.number):
        return bool(obs.shape == tuple(space.shape) and np.all(obs >= space.low)
                    and np.all(obs <= space.high))
    return False


def _check_obs(obs, space, method, remarks):
    """Gymnasium's check_obs: type and dtype are warnings; outside the space an error at reset
    (Gymnasium's reset check asserts it), a warning after a step (its passive checker)."""
    pre = f"{method}: the observation"
    if _is_box(space) and tuple(space.shape) != ():
        if not isinstance(obs, np.ndarray):
            remarks.add(f"{pre} is a {type(obs).__name__}, not a numpy array")
        elif obs.dtype != space.dtype:
            remarks.add(f"{pre} has dtype {obs.dtype}, observation_space.dtype is {space.dtype}")
    if not _within(obs, space):
        text = f"{pre} {obs!r} is outside observation_space"
        if method == "reset":
            raise AssertionError(text)
        remarks.add(text)


def _check_step_result(result, env, where, remarks):
    assert isinstance(result, tuple) and len(result) == 5, (
        f"{where}: step must return (obs, reward, terminated, truncated, info), got "
        f"{type(result).__name__}"
        + (f" of length {len(result)}" if isinstance(result, tuple) else ""))
    obs, reward, terminated, truncated, info = result
    _check_obs(obs, env.observation_space, "step", remarks)
    if isinstance(reward, (bool, np.bool_)) or not (
            np.issubdtype(type(reward), np.integer) or np.issubdtype(type(reward), np.floating)):
        remarks.add(f"step: the reward is a {type(reward).__name__}, expected a float, int, "
                    f"np.integer or np.floating")
    elif not np.isfinite(reward):
        remarks.add(f"step: reward {reward} is not finite")
    for name, flag in (("terminated", terminated), ("truncated", truncated)):
        if not isinstance(flag, (bool, np.bool_)):
            remarks.add(f"step: {name} is a {type(flag).__name__}, expected bool")
    assert isinstance(info, dict), f"{where}: info is a {type(info).__name__}, expected dict"
    return obs, reward, bool(terminated), bool(truncated)


def _signature(fn):
    """(parameter names, whether it takes **kwargs, the default of `seed`) of fn, or None when
    Python cannot introspect it (compiled methods: read from pybind11's docstring)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        sig = None
    if sig is not None:
        params = sig.parameters
        var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
        seed = params.get("seed")
        default = seed.default if seed is not None else None
        return set(params), var_kw, (None if default is inspect.Parameter.empty else default)
    doc = getattr(fn, "__doc__", "") or ""
    first = doc.splitlines()[0] if doc else ""
    if "(" in first and ")" in first:  # "reset(self, *, seed: ... = None, options: ... = None)"
        inner = first[first.index("(") + 1:first.rindex(")")]
        names = {p.split(":")[0].split("=")[0].strip() for p in inner.split(",") if p.strip()}
        return names, any(n.startswith("**") for n in names), None
    return None


def _check_spaces(env, seed, remarks):
    if not hasattr(env, "action_space"):
        raise AttributeError("the environment has no action_space")
    if not hasattr(env, "observation_space"):
        raise AttributeError("the environment has no observation_space")
    act, obs_space = env.action_space, env.observation_space
    if not _is_discrete(act):
        if _is_space(act) or isinstance(act, _spaces.Space):
            raise TypeError(f"action_space is a {type(act).__name__}: only Discrete action "
                            f"spaces are supported (rkhs trains on discrete actions)")
        raise TypeError(f"action_space is a {type(act).__name__}: expected a Discrete space "
                        f"(rkhs.Discrete, gymnasium.spaces.Discrete or an object with n, "
                        f"sample(), contains() and seed())")
    if not _is_space(obs_space):
        raise TypeError(f"observation_space is a {type(obs_space).__name__}: expected a space "
                        f"(rkhs.Box, gymnasium.spaces.Box or an object with shape, dtype, "
                        f"sample(), contains() and seed())")
    n, start = int(act.n), int(getattr(act, "start", 0))
    assert n >= 1, f"action_space.n = {n}: must be >= 1"
    assert tuple(getattr(act, "shape", ()) or ()) == (), \
        f"action_space.shape = {act.shape}: a Discrete space's is ()"
    if _is_box(obs_space):
        low, high = np.asarray(obs_space.low), np.asarray(obs_space.high)
        shape = tuple(obs_space.shape)
        assert low.shape == shape, f"observation_space: low's shape {low.shape} != shape {shape}"
        assert high.shape == shape, f"observation_space: high's shape {high.shape} != shape {shape}"
        if np.any(low == high):
            remarks.add("observation_space: low and high are equal in some component")
        elif np.any(high < low):
            remarks.add("observation_space: low > high in some component")
        dtype = np.dtype(obs_space.dtype)
        if not np.issubdtype(dtype, np.number):
            remarks.add(f"observation_space.dtype is {dtype}: rkhs's trainers read numbers")
        elif dtype != np.float32:
            remarks.add(f"observation_space.dtype is {dtype} (Gymnasium's classic-control "
                        f"environments use float32)")
    # the spaces' own sampling is seedable and consistent
    act.seed(seed)
    a1 = [act.sample() for _ in range(20)]
    act.seed(seed)
    a2 = [act.sample() for _ in range(20)]
    assert [int(a) for a in a1] == [int(a) for a in a2], \
        "action_space.sample() is not repeatable under seed()"
    assert all(act.contains(a) for a in a1), "action_space.sample() left the space"
    assert not act.contains(start + n) and not act.contains(start - 1), \
        "action_space.contains accepts out-of-range actions"
    obs_space.seed(seed)
    assert obs_space.contains(obs_space.sample()), "observation_space.sample() left the space"
    return act, obs_space, n, start


def _check_reset(env, obs_space, seed, nondeterministic, remarks):
    signature = _signature(env.reset)
    if signature is None:
        remarks.add("reset's signature cannot be introspected; checked by calling it")
    else:
        params, var_kw, seed_default = signature
        assert "seed" in params or var_kw, "reset must take a `seed` keyword"
        assert "options" in params or var_kw, "reset must take an `options` keyword"
        if seed_default is not None:
            remarks.add(f"reset's seed defaults to {seed_default!r}, not None (every reset "
                        f"would then be the same)")
    result = env.reset(seed=seed, options=None)
    assert isinstance(result, tuple) and len(result) == 2, (
        f"reset must return (obs, info), got {type(result).__name__}"
        + (f" of length {len(result)}" if isinstance(result, tuple) else ""))
    obs0, info = result
    _check_obs(obs0, obs_space, "reset", remarks)
    assert isinstance(info, dict), f"reset: info is a {type(info).__name__}, expected dict"
    obs_next, _ = env.reset()
    _check_obs(obs_next, obs_space, "reset", remarks)
    if not nondeterministic:
        obs0b, _ = env.reset(seed=seed)
        assert _equivalent(obs0, obs0b, exact=False), \
            "reset(seed=s) twice gave different observations"
        if not _equivalent(obs0, obs0b, exact=True):
            remarks.add("reset(seed=s) twice gave observations equal to 1e-5 but not exactly")
        # reset() after reset(seed) continues the seeded generator: the same in a second run
        again, _ = env.reset()
        assert _equivalent(obs_next, again, exact=False), \
            "reset() after reset(seed=s) is not repeatable"
        if not _equivalent(obs_next, again, exact=True):
            remarks.add("reset() after reset(seed=s) repeats to 1e-5 but not exactly")
    others = [env.reset(seed=seed + k)[0] for k in range(1, 6)]
    if all(np.array_equal(o, obs0) for o in others):
        remarks.add("reset gives the same observation for every seed (a deterministic start)")


def _rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    trace = [np.array(obs, copy=True)]
    for a in actions:
        obs, r, te, tr, _ = env.step(a)
        trace.append((np.array(obs, copy=True), r, te, tr))
        if te or tr:
            break
    return trace


def _same_trajectory(t1, t2, what, remarks):
    assert len(t1) == len(t2), f"{what}: episodes of {len(t1) - 1} and {len(t2) - 1} steps"
    for k, (x, y) in enumerate(zip(t1, t2)):
        if k == 0:
            _same(x, y, f"{what}: the initial observation", remarks)
            continue
        _same(x[0], y[0], f"{what}: the observation of step {k}", remarks)
        _same(x[1], y[1], f"{what}: the reward of step {k}", remarks)
        assert bool(x[2]) == bool(y[2]) and bool(x[3]) == bool(y[3]), \
            f"{what}: the flags of step {k} differ"


def _time_limit(spec):
    """spec.max_episode_steps (an rkhs.EnvSpec, Gymnasium's EnvSpec or any object with the
    attribute), else a mapping's "max_episode_steps" (0 for none); None when there is none."""
    limit = getattr(spec, "max_episode_steps", None)
    if limit is None and isinstance(spec, Mapping):
        limit = spec.get("max_episode_steps")
    return int(limit) if limit else None


def check_env(env, steps=2000, seed=0):
    """Checks `env` (an rkhs.Env or any object with Gymnasium's API) and returns the warnings
    (each also emitted as a UserWarning); raises on an error (see the module's docstring)."""
    remarks = _Remarks()
    act, obs_space, n, start = _check_spaces(env, seed, remarks)
    spec = getattr(env, "spec", None)
    nondeterministic = bool(getattr(spec, "nondeterministic", False))
    _check_reset(env, obs_space, seed, nondeterministic, remarks)

    # ---- step ----
    env.reset(seed=seed)
    act.seed(seed + 1)
    actions = []
    ended = terminal = False
    for t in range(steps):
        a = act.sample()
        actions.append(a)
        _, _, te, tr = _check_step_result(env.step(a), env, f"step {t}", remarks)
        if t == 0 and not nondeterministic and _time_limit(spec) != 1:
            assert not tr, "truncated after one step"
        if te or tr:
            ended, terminal = True, te
            break
    if not ended:
        remarks.add(f"no episode ended within {steps} steps")
    elif terminal:
        # stepping past a terminal state (Gymnasium's environments warn; rkhs's raise)
        try:
            env.step(act.sample())
        except Exception:  # noqa: BLE001  (any refusal will do)
            pass
        else:
            remarks.add("step after a terminal state was accepted")
    # actions outside the space: refused by raising anything (rkhs.Error, an assert, ...)
    for bad in (start - 1, start + n):
        env.reset(seed=seed)
        try:
            env.step(bad)
        except Exception:  # noqa: BLE001
            pass
        else:
            remarks.add(f"step({bad}) outside the action space was accepted")
    # Python ints and NumPy integers are both actions (Gymnasium's sample() returns np.int64)
    env.reset(seed=seed)
    _check_step_result(env.step(np.int64(start)), env, f"step(np.int64({start}))", remarks)
    env.reset(seed=seed)
    _check_step_result(env.step(start), env, f"step({start})", remarks)

    # ---- determinism: the same seed and actions give the same trajectory ----
    if not nondeterministic:
        t1 = _rollout(env, seed, actions)
        _same_trajectory(t1, _rollout(env, seed, actions),
                         "the same seed and actions twice", remarks)
        if hasattr(env, "clone"):
            _same_trajectory(t1, _rollout(env.clone(), seed, actions),
                             "a clone with the same seed and actions", remarks)

    # ---- the time limit: truncated exactly at spec.max_episode_steps unless terminated ----
    limit = _time_limit(spec)
    if limit is not None:
        env.reset(seed=seed)
        for t in range(1, limit + 1):
            _, _, te, tr, _ = env.step(start)
            if te:
                break
            if tr:
                assert t == limit, f"truncated at step {t}, the time limit is {limit}"
                break
            assert t < limit, (f"not truncated at step {t}, the time limit is {limit} "
                               f"(spec.max_episode_steps)")
    return list(remarks)
