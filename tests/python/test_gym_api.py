"""The environments as Gymnasium 1.x users expect them: env.spec as an EnvSpec, np_random,
pickle / deepcopy continuing the same trajectory, close(), reset(options=...), make(id, **physics),
and the process-wide thread count (rkhs.set_num_threads seen from another Python thread)."""
import copy
import json
import math
import pickle
import threading

import numpy as np
import pytest

import rkhs


def trajectory(env, steps, start=0):
    """Steps `env` with actions a_t = (7 t + 3) mod A, resetting (unseeded) after every episode;
    returns the observations, rewards and flags as one list (bit-comparable)."""
    out = []
    n = env.action_space.n
    for t in range(start, start + steps):
        obs, r, te, tr, _ = env.step((7 * t + 3) % n)
        out.append((obs.tobytes(), r, te, tr))
        if te or tr:
            obs, _ = env.reset()
            out.append((obs.tobytes(),))
    return out


def vector_trajectory(venv, steps):
    out = []
    n = venv.single_action_space.n
    for t in range(steps):
        actions = (np.arange(venv.num_envs) * 5 + 7 * t + 3) % n
        obs, r, te, tr, _ = venv.step(actions)
        out.append((obs.tobytes(), r.tobytes(), te.tobytes(), tr.tobytes()))
    return out


# Every environment and backend, with options whose steps draw from the generator where the
# environment has such draws (Acrobot's torque noise; the bandit's rewards always draw), and a
# short CartPole time limit so that truncations happen within the runs.
CASES = [("cartpole", {"backend": "analytic", "max_episode_steps": 40}),
         ("cartpole", {"backend": "box2d", "max_episode_steps": 40}),
         ("acrobot", {"backend": "analytic", "torque_noise_max": 0.5, "max_episode_steps": 30}),
         ("acrobot", {"backend": "box2d", "torque_noise_max": 0.5, "max_episode_steps": 30}),
         ("bandit", {"num_arms": 3})]


# ---- 1. env.spec ------------------------------------------------------------------------------

def test_spec_has_gymnasiums_fields_and_the_description_as_items():
    env = rkhs.make("CartPole-v1", backend="box2d", gravity=9.81)
    spec = env.spec
    assert isinstance(spec, rkhs.EnvSpec)
    assert spec.id == "rkhs/CartPole-v1"
    assert (spec.namespace, spec.name, spec.version) == ("rkhs", "CartPole", 1)
    assert spec.max_episode_steps == 500 and spec.reward_threshold == 475.0
    assert spec.kwargs == {"backend": "box2d", "gravity": 9.81}
    assert spec.nondeterministic is False
    # the dict of `rkhs env info` as items, as before
    assert spec["max_episode_steps"] == 500 and spec["name"] == "cartpole"
    assert spec["parameters"]["gravity"] == 9.81 and spec["backend"] == "box2d"
    assert "state_names" in spec and dict(spec)["obs_dim"] == 4
    assert spec.get("no such key") is None
    # printable and serializable
    assert "rkhs/CartPole-v1" in repr(spec)
    doc = json.loads(spec.to_json())
    assert doc["id"] == "rkhs/CartPole-v1" and doc["kwargs"] == {"backend": "box2d", "gravity": 9.81}
    json.dumps(dict(spec))
    again = pickle.loads(pickle.dumps(spec))
    assert again == spec and again["parameters"] == spec["parameters"]
    assert "max_episode_steps=500" in spec.pprint(disable_print=True)


def test_spec_ids_limits_and_thresholds_of_every_environment():
    assert rkhs.make("acrobot").spec.id == "rkhs/Acrobot-v1"
    assert rkhs.make("acrobot").spec.reward_threshold == -100.0
    bandit = rkhs.make("bandit").spec
    assert bandit.id == "rkhs/Bandit-v0" and bandit.max_episode_steps is None
    assert bandit.reward_threshold is None and bandit["max_episode_steps"] == 0
    raw = rkhs.make("cartpole", max_episode_steps=0).spec
    assert raw.max_episode_steps is None and raw.kwargs == {"max_episode_steps": 0}
    assert rkhs.make("cartpole", max_episode_steps=7).spec.max_episode_steps == 7
    venv = rkhs.make_vec("rkhs/CartPole-v1", 3, masspole=0.2)
    assert venv.spec.id == "rkhs/CartPole-v1" and venv.spec.kwargs == {"masspole": 0.2}
    assert venv.spec.max_episode_steps == 500


def test_spec_kwargs_rebuild_the_same_environment():
    env = rkhs.make("cartpole", backend="box2d", masspole=0.3, max_episode_steps=50,
                    render_mode="rgb_array")
    assert env.spec.kwargs["render_mode"] == "rgb_array"
    for other in (rkhs.make(env.spec.id, **env.spec.kwargs), env.spec.make()):
        assert other.spec == env.spec and other.render_mode == "rgb_array"
        env.reset(seed=5)
        other.reset(seed=5)
        assert trajectory(env, 120) == trajectory(other, 120)


# ---- 2. np_random -----------------------------------------------------------------------------

def gymnasium_np_random(seed):
    """gymnasium.utils.seeding.np_random(seed)'s generator, written out."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))


def test_np_random_is_seeded_from_the_reset_seed_as_gymnasiums():
    env = rkhs.make("cartpole")
    env.reset(seed=42)
    assert env.np_random_seed == 42
    assert isinstance(env.np_random, np.random.Generator)
    np.testing.assert_array_equal(env.np_random.random(5), gymnasium_np_random(42).random(5))
    env.reset()  # an unseeded reset neither reseeds nor replaces it
    assert env.np_random_seed == 42
    np.testing.assert_array_equal(env.np_random.random(3), gymnasium_np_random(42).random(8)[5:])
    env.reset(seed=7)
    np.testing.assert_array_equal(env.np_random.integers(0, 100, 4),
                                  gymnasium_np_random(7).integers(0, 100, 4))
    venv = rkhs.make_vec("cartpole", 4)
    venv.reset(seed=9)
    assert venv.np_random_seed == 9
    np.testing.assert_array_equal(venv.np_random.random(2), gymnasium_np_random(9).random(2))


def test_np_random_read_before_reset_seeds_the_first_reset():
    env = rkhs.make("cartpole")
    seed = env.np_random_seed  # drawn from the OS, as Gymnasium's
    assert isinstance(seed, int) and 0 <= seed < 2**64
    first = env.np_random.random()
    obs, info = env.reset()
    assert info["seed"] == seed  # the environment's generator got the same seed
    replay = rkhs.make("cartpole")
    np.testing.assert_array_equal(replay.reset(seed=seed)[0], obs)
    assert first == gymnasium_np_random(seed).random()
    # never read: the first reset's drawn seed is np_random's
    fresh = rkhs.make("cartpole")
    _, info = fresh.reset()
    assert fresh.np_random_seed == info["seed"]


def test_np_random_can_be_assigned():
    env = rkhs.make("acrobot")
    env.np_random = np.random.default_rng(3)
    assert env.np_random_seed == -1
    assert env.np_random.random() == np.random.default_rng(3).random()
    with pytest.raises(rkhs.Error, match="np_random = .*numpy.random.Generator"):
        env.np_random = 3


# ---- 3. pickle and deepcopy -------------------------------------------------------------------

@pytest.mark.parametrize("name,options", CASES)
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_copy_continues_the_same_trajectory_rng_included(name, options, how):
    env = rkhs.make(name, **options)
    env.reset(seed=2024)
    trajectory(env, 57)  # mid-episode, after resets: the generators have advanced
    env.np_random.random(3)
    other = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert other is not env and other.spec == env.spec
    np.testing.assert_array_equal(other.state, env.state)
    assert trajectory(env, 400, 57) == trajectory(other, 400, 57)
    assert env.np_random.random() == other.np_random.random()
    assert env.reset()[0].tobytes() == other.reset()[0].tobytes()  # the unseeded stream too


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_vector_copy_continues_every_copy_and_the_pending_autoresets(how):
    venv = rkhs.make_vec("cartpole", 6, max_episode_steps=25)
    venv.reset(seed=11)
    vector_trajectory(venv, 33)  # some copies ended on the last step (autoreset pending)
    other = pickle.loads(pickle.dumps(venv)) if how == "pickle" else copy.deepcopy(venv)
    assert other.num_envs == 6
    assert vector_trajectory(venv, 200) == vector_trajectory(other, 200)
    acro = rkhs.make_vec("acrobot", 3, backend="box2d", torque_noise_max=0.4)
    acro.reset(seed=1)
    vector_trajectory(acro, 10)
    twin = pickle.loads(pickle.dumps(acro)) if how == "pickle" else copy.deepcopy(acro)
    assert vector_trajectory(acro, 80) == vector_trajectory(twin, 80)


def test_pickle_keeps_an_unstarted_or_closed_environment_so():
    env = pickle.loads(pickle.dumps(rkhs.make("cartpole")))
    _, info = env.reset()
    assert "seed" in info  # never seeded: the first reset still draws its seed
    closed = rkhs.make("cartpole")
    closed.close()
    again = pickle.loads(pickle.dumps(closed))
    assert again.closed
    with pytest.raises(rkhs.Error, match="closed"):
        again.reset(seed=0)
    with pytest.raises(rkhs.Error, match="not a state of this version"):
        rkhs.Env.__new__(rkhs.Env).__setstate__(("other", "cartpole", {}, False, False, b"", ()))


# ---- 4. close ---------------------------------------------------------------------------------

def test_close_releases_and_further_use_raises_a_clear_error():
    env = rkhs.make("cartpole", render_mode="rgb_array")
    env.reset(seed=0)
    assert not env.closed
    env.close()
    env.close()  # a second close does nothing, as in Gymnasium
    assert env.closed and "closed" in repr(env)
    for call in (lambda: env.step(0), lambda: env.reset(seed=1), lambda: env.reset(),
                 env.render, env.clone, lambda: env.state, lambda: env.set_state(np.zeros(4))):
        with pytest.raises(rkhs.Error, match="the environment 'cartpole' is closed"):
            call()
    with pytest.raises(rkhs.Error, match="closed"):
        rkhs.RkhsPpo({"training.max_iterations": 1}).train(env)
    assert env.spec.id == "rkhs/CartPole-v1"  # the spec stays readable
    venv = rkhs.make_vec("cartpole", 3)
    venv.reset(seed=0)
    venv.close()
    venv.close()
    assert venv.closed
    with pytest.raises(rkhs.Error, match="VectorEnv.step: the environments are closed"):
        venv.step([0, 1, 0])
    with pytest.raises(rkhs.Error, match="VectorEnv.reset: the environments are closed"):
        venv.reset(seed=0)


# ---- 5. reset(options=...) --------------------------------------------------------------------

@pytest.mark.parametrize("name", ["cartpole", "acrobot"])
@pytest.mark.parametrize("backend", ["analytic", "box2d"])
def test_reset_options_low_high_draw_as_the_environment_with_that_reset_range(name, backend):
    env = rkhs.make(name, backend=backend)
    # The reference: the same environment built with the range as its parameters.
    ref = rkhs.make(name, backend=backend, reset_low=-0.3, reset_high=0.2)
    obs, _ = env.reset(seed=3, options={"low": -0.3, "high": 0.2})
    np.testing.assert_array_equal(obs, ref.reset(seed=3)[0])
    np.testing.assert_array_equal(env.state, ref.state)
    assert env.np_random_seed == 3
    np.testing.assert_array_equal(env.reset(options={"low": -0.3, "high": 0.2})[0],
                                  ref.reset()[0])  # unseeded: the generator goes on
    # One bound given: the other is the environment's own (CartPole +-0.05, Acrobot +-0.1).
    default_high = 0.05 if name == "cartpole" else 0.1
    half = rkhs.make(name, backend=backend, reset_low=-0.5, reset_high=default_high)
    np.testing.assert_array_equal(env.reset(seed=8, options={"low": -0.5})[0],
                                  half.reset(seed=8)[0])
    for _ in range(30):
        env.reset(options={"low": 0.01, "high": 0.02})
        assert np.all(env.state >= 0.01 - 1e-7) and np.all(env.state <= 0.02 + 1e-7)
    # {} and None are no options
    plain = rkhs.make(name, backend=backend)
    np.testing.assert_array_equal(env.reset(seed=4, options={})[0], plain.reset(seed=4)[0])


def test_reset_options_continue_the_episode_as_the_reference():
    env = rkhs.make("cartpole")
    ref = rkhs.make("cartpole", reset_low=-0.2, reset_high=0.2)
    env.reset(seed=21, options={"low": -0.2, "high": 0.2})
    ref.reset(seed=21)
    for t in range(60):
        a = (7 * t + 3) % 2
        one, two = env.step(a), ref.step(a)
        assert one[0].tobytes() == two[0].tobytes() and one[1:4] == two[1:4]
        if one[2] or one[3]:
            break


def test_reset_options_are_refused_naming_the_key_or_value():
    env = rkhs.make("cartpole")
    with pytest.raises(rkhs.Error, match=r"options\['reset_mask'\]: unknown reset option \(known: low, high\)"):
        env.reset(seed=0, options={"reset_mask": 1})
    with pytest.raises(rkhs.Error, match=r"options\['low'\] = 0.2 > options\['high'\] = 0.1"):
        env.reset(seed=0, options={"low": 0.2, "high": 0.1})
    with pytest.raises(rkhs.Error, match=r"options\['high'\] = 'x': not a real number"):
        env.reset(options={"high": "x"})
    with pytest.raises(rkhs.Error, match=r"options\['low'\] = True: not a real number"):
        env.reset(options={"low": True})
    with pytest.raises(rkhs.Error, match=r"options\['low'\] = nan: must be finite"):
        env.reset(options={"low": math.nan})
    with pytest.raises(rkhs.Error, match="options = .*expected a dict or None"):
        env.reset(options=[("low", 0.1)])
    with pytest.raises(rkhs.Error, match="'low' / 'high' do not apply"):
        rkhs.make("bandit").reset(seed=0, options={"low": 0.0})
    venv = rkhs.make_vec("cartpole", 2)
    with pytest.raises(rkhs.Error, match=r"options\['foo'\]"):
        venv.reset(seed=0, options={"foo": 1})


def test_vector_reset_options_apply_to_every_copy():
    venv = rkhs.make_vec("acrobot", 3)
    obs, _ = venv.reset(seed=10, options={"low": -0.4, "high": 0.4})
    for i in range(3):
        single = rkhs.make("acrobot", reset_low=-0.4, reset_high=0.4)
        np.testing.assert_array_equal(obs[i], single.reset(seed=10 + i)[0])


# ---- 6. make(id, **physics) -------------------------------------------------------------------

def gymnasium_cartpole_step(s, action, gravity=9.8, masscart=1.0, masspole=0.1, length=0.5,
                            force_mag=10.0, tau=0.02):
    """Gymnasium's CartPoleEnv.step (explicit Euler), written out."""
    x, x_dot, theta, theta_dot = s
    force = force_mag if action == 1 else -force_mag
    costheta, sintheta = math.cos(theta), math.sin(theta)
    total_mass = masspole + masscart
    polemass_length = masspole * length
    temp = (force + polemass_length * theta_dot**2 * sintheta) / total_mass
    thetaacc = (gravity * sintheta - costheta * temp) / (
        length * (4.0 / 3.0 - masspole * costheta**2 / total_mass))
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    return np.array([x + tau * x_dot, x_dot + tau * xacc, theta + tau * theta_dot,
                     theta_dot + tau * thetaacc])


def test_make_sets_the_physics_constants_by_gymnasium_id():
    constants = {"gravity": 3.7, "masscart": 2.0, "masspole": 0.2, "length_half_pole": 0.8,
                 "force_mag": 7.0, "tau": 0.01}
    physics = {**constants, "length": constants["length_half_pole"]}
    del physics["length_half_pole"]
    env = rkhs.make("CartPole-v1", **constants, float32_observations=False)
    for key, value in constants.items():
        assert env.spec["parameters"][key] == value and env.options[key] == value
    env.reset(seed=1)
    s = env.state.copy()
    for t in range(40):
        a = (7 * t + 3) % 2
        _, _, terminated, _, _ = env.step(a)
        s = gymnasium_cartpole_step(s, a, **physics)
        # float64 on both sides, the same operations in a different order: round-off only
        np.testing.assert_allclose(env.state, s, rtol=0, atol=1e-12)
        if terminated:
            break
    # the constants change the dynamics (not ignored): the default environment differs
    default = rkhs.make("CartPole-v1", float32_observations=False)
    default.reset(seed=1)
    default.step(1)
    env.reset(seed=1)
    env.step(1)
    assert not np.array_equal(default.state, env.state)
    acro = rkhs.make("rkhs/Acrobot-v1", link_mass_1=2.0)
    assert acro.spec["parameters"]["link_mass_1"] == 2.0


def test_make_refuses_bad_constants_naming_the_key():
    with pytest.raises(rkhs.Error, match="masspole = -1"):
        rkhs.make("CartPole-v1", masspole=-1.0)
    with pytest.raises(rkhs.Error, match="gravity = 'x'"):
        rkhs.make("CartPole-v1", gravity="x")
    with pytest.raises(rkhs.Error, match="masspol"):
        rkhs.make("CartPole-v1", masspol=0.2)
    with pytest.raises(rkhs.Error, match=r"env = CartPole-v0: unknown .*cartpole \(CartPole-v1\)"):
        rkhs.make("CartPole-v0")


# ---- 7. threads -------------------------------------------------------------------------------

def seen_from_another_thread():
    out = {}
    t = threading.Thread(target=lambda: out.update(seen=rkhs._rkhs._threads_seen(),
                                                  count=rkhs.get_num_threads()))
    t.start()
    t.join()
    return out["seen"], out["count"]


def test_set_num_threads_is_process_wide():
    before = rkhs.get_num_threads()
    try:
        for n in (1, 2, 3):
            rkhs.set_num_threads(n)
            # (team size of a toolkit region, the OpenMP count Eigen reads inside a call)
            assert seen_from_another_thread() == ((n, n), n)
            assert rkhs._rkhs._threads_seen() == (n, n)
        with pytest.raises(rkhs.Error, match="threads = 0"):
            rkhs.set_num_threads(0)
    finally:
        rkhs.set_num_threads(before)
