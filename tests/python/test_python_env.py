"""Training on a Python environment: a pure-Python CartPole written here from Gymnasium's
CartPole-v1 equations (explicit Euler, the constants of docs/environments.md) steps exactly as the
C++ analytic rkhs.make("cartpole"), and RkhsPpo, PpoClip and ContinuousIrl trained on it give the
records of the C++ environment with the same seed. A Python exception in step / reset leaves
train() as itself, anything that is not a Discrete-action, 1-D-Box environment is a TypeError
naming what is missing, and Ctrl-C inside the Python environment keeps the completed
iterations."""
import math
import signal
from types import SimpleNamespace

import numpy as np
import pytest

import rkhs
from conftest import interrupted

MASK = (1 << 64) - 1


def splitmix64(x):
    """rkhs::base::SplitMix64 (Steele, Lea & Flood 2014)."""
    x = (x + 0x9E3779B97F4A7C15) & MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & MASK
    return x ^ (x >> 31)


class Mt19937_64:
    """std::mt19937_64 (Matsumoto & Nishimura's MT19937-64), from its definition."""

    def __init__(self, seed):
        self.mt = [seed & MASK]
        for i in range(1, 312):
            prev = self.mt[-1]
            self.mt.append((6364136223846793005 * (prev ^ (prev >> 62)) + i) & MASK)
        self.index = 312

    def __call__(self):
        if self.index >= 312:
            mt = self.mt
            for i in range(312):
                x = (mt[i] & 0xFFFFFFFF80000000) | (mt[(i + 1) % 312] & 0x7FFFFFFF)
                xa = x >> 1
                if x & 1:
                    xa ^= 0xB5026F5AA96619E9
                mt[i] = mt[(i + 156) % 312] ^ xa
            self.index = 0
        y = self.mt[self.index]
        self.index += 1
        y ^= (y >> 29) & 0x5555555555555555
        y ^= (y << 17) & 0x71D67FFFEDA60000
        y ^= (y << 37) & 0xFFF7EEE000000000
        y ^= y >> 43
        return y & MASK


class PyCartPole:
    """Gymnasium's CartPole-v1 with its TimeLimit(500), in Python: the same API as gym.make's.
    The initial state is drawn as the C++ environments draw theirs (rkhs/base/random.hpp: an
    mt19937_64 seeded with SplitMix64(seed), U[-0.05, 0.05) from the top 53 bits of a draw), so
    that a seed gives the same episode; reset() without a seed goes on with the same generator."""

    gravity, masscart, masspole, length, force_mag, tau = 9.8, 1.0, 0.1, 0.5, 10.0, 0.02
    theta_threshold_radians = 12 * 2 * math.pi / 360
    x_threshold = 2.4

    def __init__(self):
        self.total_mass = self.masspole + self.masscart
        self.polemass_length = self.masspole * self.length
        high = np.array([self.x_threshold * 2, np.inf, self.theta_threshold_radians * 2, np.inf],
                        dtype=np.float32)
        self.action_space = rkhs.Discrete(2)
        self.observation_space = rkhs.Box(-high, high, dtype=np.float32)
        self.spec = SimpleNamespace(id="PyCartPole-v1", max_episode_steps=500,
                                    reward_threshold=475.0)
        self.rng = Mt19937_64(splitmix64(0))  # never seeded: as if seeded with 0 (the C++ rule)
        self.state = None
        self.elapsed = 0

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = Mt19937_64(splitmix64(seed))
        low, high = -0.05, 0.05
        self.state = [low + (high - low) * ((self.rng() >> 11) * 2.0**-53) for _ in range(4)]
        self.elapsed = 0
        return np.array(self.state, dtype=np.float32), {}

    def step(self, action):
        x, x_dot, theta, theta_dot = self.state
        force = self.force_mag if action == 1 else -self.force_mag
        costheta = math.cos(theta)
        sintheta = math.sin(theta)
        temp = (force + self.polemass_length * (theta_dot * theta_dot) * sintheta) / self.total_mass
        thetaacc = (self.gravity * sintheta - costheta * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * costheta * costheta / self.total_mass))
        xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass
        x = x + self.tau * x_dot
        x_dot = x_dot + self.tau * xacc
        theta = theta + self.tau * theta_dot
        theta_dot = theta_dot + self.tau * thetaacc
        self.state = [x, x_dot, theta, theta_dot]
        terminated = bool(x < -self.x_threshold or x > self.x_threshold
                          or theta < -self.theta_threshold_radians
                          or theta > self.theta_threshold_radians)
        self.elapsed += 1
        truncated = self.elapsed >= self.spec.max_episode_steps
        return np.array(self.state, dtype=np.float32), 1.0, terminated, truncated, {}


def test_the_mt19937_64_here_is_the_standard_one():
    # The C++ standard ([rand.predef]): the 10000th draw of a default-constructed mt19937_64.
    g = Mt19937_64(5489)
    for _ in range(9999):
        g()
    assert g() == 9981545732273789042


def test_python_cartpole_steps_as_the_cxx_analytic_one():
    """Same observations (float32, exactly), rewards and flags for seeded action sequences over
    several episodes, seeded and unseeded resets. The float64 states are compared to 1e-12: the
    C++ build may contract a*b + c into one FMA (-march=native) where Python rounds twice, a
    difference of about 1e-16 relative per step that a random policy's 10-100 step episodes do
    not amplify past 1e-13; the float32 observations it could flip (chance ~1e-9 per value) are
    then equal."""
    py, cxx = PyCartPole(), rkhs.make("cartpole")
    actions = np.random.default_rng(0)
    steps = 0
    for episode in range(12):
        seed = None if episode % 3 == 2 else 100 + episode
        a, _ = py.reset(seed=seed)
        b, _ = cxx.reset(seed=seed)
        assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b), episode
        while True:
            action = int(actions.integers(2))
            a, ra, ta, tra, _ = py.step(action)
            b, rb, tb, trb, _ = cxx.step(action)
            steps += 1
            assert np.array_equal(a, b), (episode, steps)
            assert (ra, ta, tra) == (rb, tb, trb)
            np.testing.assert_allclose(py.state, cxx.state, rtol=1e-12, atol=1e-15)
            if ta or tra:
                break
    assert steps > 150  # 12 episodes of a random policy, each ending by termination


def test_a_seeded_episode_differs_from_another_seed():
    # The comparison above can fail: another seed gives another initial observation.
    a, _ = PyCartPole().reset(seed=1)
    b, _ = rkhs.make("cartpole").reset(seed=2)
    assert not np.array_equal(a, b)


def assert_same_records(a, b):
    """Every column but the timings (*_seconds, which differ between runs) equal, NaN at the same
    places."""
    assert list(a) == list(b)
    for column in a:
        if column.endswith("_seconds"):
            continue
        np.testing.assert_array_equal(a[column], b[column], err_msg=column)


def test_rkhs_ppo_on_the_python_env_equals_the_cxx_env_bit_for_bit():
    """Every record (returns, KL, norms, evaluation returns on deep copies) equal: the trainer's
    seeds reach the Python environment's reset(seed=...), and its observations are the C++ ones
    (test above)."""
    options = {"experiment.seed": 3, "training.max_iterations": 4, "samples.initial": 300,
               "eval.every": 2, "eval.episodes": 3}
    on_py = rkhs.RkhsPpo(options).train(PyCartPole())
    on_cxx = rkhs.RkhsPpo(options).train(rkhs.make("cartpole"))
    assert on_py.status == on_cxx.status == "completed"
    assert_same_records(on_py.records, on_cxx.records)
    assert np.isfinite(on_py.records["eval_return"][1])
    for key in ("env_steps", "final_mean_return", "final_eval_return", "episodes_finished",
                "threshold"):
        assert on_py.summary[key] == on_cxx.summary[key], key
    assert on_py.summary["env_steps"] == 1200 and on_py.summary["threshold"] == 475.0
    # RkhsPpo.evaluate on deep copies of the Python environment: the C++ environment's mean.
    ppo = rkhs.RkhsPpo(options)
    ppo.train(rkhs.make("cartpole"))
    means = [rkhs.RkhsPpo.evaluate(ppo.policy, env, episodes=4, seed=9)
             for env in (PyCartPole(), rkhs.make("cartpole"))]
    assert means[0] == means[1] and means[0] > 0
    # Another seed changes the run: the equality above is not vacuous.
    other = rkhs.RkhsPpo({**options, "experiment.seed": 4}).train(PyCartPole())
    assert not np.array_equal(other.records["mean_return"], on_py.records["mean_return"])


def test_ppo_clip_on_the_python_env_equals_the_cxx_env_bit_for_bit():
    """PpoClip's 4 copies of the Python environment (deep copies, stepped one at a time) give the
    run of the C++ environment's copies (stepped in parallel): each copy has its own seeded
    streams, so neither the order nor the threads matter."""
    options = {"total_timesteps": 4 * 128 * 3, "seed": 5, "eval_every": 3, "eval_episodes": 2}
    a, b = rkhs.PpoClip(options), rkhs.PpoClip(options)
    on_py = a.train(PyCartPole())
    on_cxx = b.train(rkhs.make("cartpole"))
    assert on_py.status == "completed" and len(on_py.records["iteration"]) == 3
    assert_same_records(on_py.records, on_cxx.records)
    assert on_py.summary["env_steps"] == on_cxx.summary["env_steps"] == 1536
    assert np.array_equal(a.policy.params, b.policy.params)
    assert isinstance(a.policy, rkhs.MlpPolicy)


def expert_demos(episodes=3):
    """Transitions of a balancing rule (push toward where the pole falls) on the C++ CartPole."""
    env = rkhs.make("cartpole")
    rows = []
    for e in range(episodes):
        obs, _ = env.reset(seed=e)
        while True:
            action = int(obs[2] + 0.5 * obs[3] > 0)
            nxt, reward, terminated, truncated, _ = env.step(action)
            rows.append((obs, action, reward, nxt, float(terminated)))
            obs = nxt
            if terminated or truncated:
                break
    s, a, r, s2, d = zip(*rows)
    return rkhs.Transitions(np.array(s, float), np.array(a), np.array(r), np.array(s2, float),
                            np.array(d))


def test_continuous_irl_on_the_python_env_equals_the_cxx_env_bit_for_bit():
    """The IRL loop (discriminator, learned reward, RKHS-PPO on it) gives the same IRL and PPO
    records on the Python CartPole as on the C++ one; the learned reward is what PPO fitted
    (its records differ from plain RKHS-PPO's with the same seed)."""
    demos = expert_demos()
    options = {"experiment.seed": 2, "training.max_iterations": 4, "samples.initial": 300,
               "irl.ppo_iterations": 2, "eval.every": 0}
    on_py, on_cxx = rkhs.ContinuousIrl(options), rkhs.ContinuousIrl(options)
    ppo_py = on_py.train(PyCartPole(), demos)
    ppo_cxx = on_cxx.train(rkhs.make("cartpole"), demos)
    assert np.array_equal(on_py.records["ppo_iteration"], [2, 4])
    assert np.all(on_py.records["disc_converged"] == 1)
    assert_same_records(on_py.records, on_cxx.records)
    assert_same_records(ppo_py.records, ppo_cxx.records)
    plain = rkhs.RkhsPpo({k: v for k, v in options.items() if not k.startswith("irl.")})
    assert not np.array_equal(plain.train(PyCartPole()).records["kl"], ppo_py.records["kl"])


class Boom(Exception):
    pass


RAISED = []


class FailingCartPole(PyCartPole):
    """Raises Boom on its `fail_at`-th step (in reset when fail_at is 0)."""

    def __init__(self, fail_at):
        super().__init__()
        self.fail_at = fail_at
        self.steps = 0

    def reset(self, seed=None, options=None):
        if self.fail_at == 0:
            RAISED.append(Boom("reset failed"))
            raise RAISED[-1]
        return super().reset(seed=seed)

    def step(self, action):
        self.steps += 1
        if self.steps == self.fail_at:
            RAISED.append(Boom(f"step {self.steps} failed"))
            raise RAISED[-1]
        return super().step(action)


@pytest.mark.parametrize("trainer", [
    lambda: rkhs.RkhsPpo({"training.max_iterations": 3, "samples.initial": 200}),
    lambda: rkhs.PpoClip(total_timesteps=1024)])
def test_an_exception_in_step_or_reset_leaves_train_unchanged(trainer):
    with pytest.raises(Boom, match="step 150 failed") as info:
        trainer().train(FailingCartPole(fail_at=150))
    assert info.value is RAISED[-1]  # the very exception step raised, not a copy or a wrapper
    with pytest.raises(Boom, match="reset failed") as info:
        trainer().train(FailingCartPole(fail_at=0))
    assert info.value is RAISED[-1]


def test_a_malformed_step_return_is_a_type_error():
    class FourTuple(PyCartPole):
        def step(self, action):
            return super().step(action)[:4]  # Gymnasium 0.21's API

    with pytest.raises(TypeError, match=r"step returned .* expected \(obs, reward, terminated, "):
        rkhs.RkhsPpo({"training.max_iterations": 1}).train(FourTuple())

    class WrongShape(PyCartPole):
        def reset(self, seed=None, options=None):
            return np.zeros(3, np.float32), {}

    with pytest.raises(ValueError, match="expected 4 numbers"):
        rkhs.PpoClip(total_timesteps=1024).train(WrongShape())


def with_spaces(action_space, observation_space):
    env = PyCartPole()
    env.action_space, env.observation_space = action_space, observation_space
    return env


@pytest.mark.parametrize("train", [lambda e: rkhs.RkhsPpo().train(e),
                                   lambda e: rkhs.PpoClip().train(e)])
def test_what_is_not_a_discrete_box_environment_is_a_type_error(train):
    box4 = rkhs.Box(-1.0, 1.0, shape=(4,))
    cases = [
        (object(), r"env \(object\) has no reset\(\) method"),
        ("cartpole", r"env \(str\) has no reset\(\) method"),
        (with_spaces(rkhs.Box(-1.0, 1.0, shape=(1,)), box4),
         r"action_space \(Box\) has no integer n: only Discrete action spaces are supported"),
        (with_spaces(None, box4), "has no action_space"),
        (with_spaces(rkhs.Discrete(2), rkhs.Box(-1.0, 1.0, shape=(2, 2))),
         r"observation_space \(Box\) has shape \(2, 2\): only 1-D Box"),
        (with_spaces(rkhs.Discrete(2), None), "has no observation_space"),
        (rkhs.make_vec("cartpole", 2), r"action_space \(MultiDiscrete\) has no integer n"),
    ]
    for env, message in cases:
        with pytest.raises(TypeError, match=message):
            train(env)


def test_ctrl_c_inside_a_python_environment_keeps_the_completed_iterations():
    """SIGINT while the trainer runs: Python runs the handler in the main thread at its next
    bytecode, i.e. inside the environment's step (where the time goes), and train() raises that
    KeyboardInterrupt with the completed iterations as .result."""
    ppo = rkhs.RkhsPpo({"training.max_iterations": 10000, "samples.initial": 200,
                        "eval.every": 0})
    error, elapsed = interrupted(lambda: ppo.train(PyCartPole()), after=1.5)
    result = error.result
    assert result.status == "stopped" and "interrupted" in result.summary["training_message"]
    k = len(result.records["iteration"])
    assert 1 <= k < 10000
    assert np.array_equal(result.records["iteration"], np.arange(1, k + 1))
    assert result.summary["env_steps"] == result.records["env_steps"][-1] == 200 * k
    assert ppo.policy.num_actions == 2
    assert elapsed < 60, elapsed


def test_ctrl_c_stops_ppo_clip_at_the_next_iteration():
    trainer = rkhs.PpoClip(total_timesteps=512 * 100000)
    error, elapsed = interrupted(lambda: trainer.train(rkhs.make("cartpole")), after=1.0,
                                 send=lambda: signal.raise_signal(signal.SIGINT))
    result = error.result
    assert result.status == "stopped" and "interrupted" in result.summary["training_message"]
    assert 1 <= len(result.records["iteration"]) < 100000
    assert trainer.policy.num_actions == 2
    assert elapsed < 60, elapsed
