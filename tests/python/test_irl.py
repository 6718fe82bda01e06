"""Tabular MDPs and inverse RL from Python: against NumPy closed forms, finite differences and
the rkhs program's JSON for the same case (bit for bit)."""
import json

import numpy as np
import pytest

import rkhs
from conftest import run_rkhs


def test_evaluate_policy_matches_a_numpy_solve():
    mdp = rkhs.TabularMdp.garnet(num_states=12, num_actions=3, branching=4, seed=2, gamma=0.9)
    S, A = mdp.num_states, mdp.num_actions
    g = np.random.default_rng(0)
    pi = g.random((S, A))
    pi /= pi.sum(1, keepdims=True)
    P = mdp.transitions.reshape(S, A, S)
    R = mdp.rewards()
    P_pi = np.einsum("sa,sat->st", pi, P)
    v = np.linalg.solve(np.eye(S) - mdp.gamma * P_pi, (pi * R).sum(1))
    out = rkhs.evaluate_policy(mdp, pi)
    np.testing.assert_allclose(out["v"], v, atol=1e-10)  # cond(I - gamma P) <= 19: 1e-10 is loose
    np.testing.assert_allclose(out["q"], R + mdp.gamma * P @ v, atol=1e-10)
    assert out["expected_return"] == pytest.approx(mdp.initial @ v, abs=1e-10)
    rho = rkhs.discounted_occupancy(mdp, pi)
    assert rho.sum() == pytest.approx(1.0, abs=1e-12)


def test_soft_values_satisfy_the_soft_bellman_equation():
    mdp = rkhs.TabularMdp.garnet(num_states=8, num_actions=2, seed=5)
    sv = rkhs.solve_soft_values(mdp, method="policy-iteration", tolerance=1e-13)
    P = mdp.transitions.reshape(8, 2, 8)
    q = mdp.rewards() + mdp.gamma * P @ sv["v"]
    np.testing.assert_allclose(sv["q"], q, atol=1e-11)
    np.testing.assert_allclose(sv["v"], np.log(np.exp(q).sum(1)), atol=1e-11)
    assert sv["report"]["termination"] == "converged"


def test_dual_gradient_matches_finite_differences():
    mdp = rkhs.TabularMdp.garnet(num_states=6, num_actions=2, seed=1).with_soft_optimal_expert()
    g = np.random.default_rng(3)
    theta = g.normal(size=mdp.feature_dim)
    e = rkhs.evaluate_dual(mdp, theta, soft__method="policy-iteration", soft__tolerance=1e-13)
    h = 1e-5
    fd = np.array([(rkhs.evaluate_dual(mdp, theta + h * u, soft__method="policy-iteration",
                                       soft__tolerance=1e-13)["dual"]
                    - rkhs.evaluate_dual(mdp, theta - h * u, soft__method="policy-iteration",
                                         soft__tolerance=1e-13)["dual"]) / (2 * h)
                   for u in np.eye(mdp.feature_dim)])
    # central differences: O(h^2) truncation ~1e-10 and round-off ~1e-16 / h ~ 1e-11
    np.testing.assert_allclose(e["gradient"], fd, atol=1e-8)


def test_reward_updates_converge_to_g_star():
    mdp = rkhs.TabularMdp.kakade_two_state()
    star = rkhs.minimize_dual(mdp.with_soft_optimal_expert())
    assert star["termination"] == "converged" and star["gradient_norm"] < 1e-10
    rep = rkhs.run_reward_updates(mdp.with_soft_optimal_expert(), rule="functional", step=0.5,
                                  iterations=60)
    gaps = rep["records"]["gap"]
    assert rep["termination"] == "converged" and gaps[-1] <= 1e-8 < gaps[0]
    assert rep["g_star"] == pytest.approx(star["dual"], abs=1e-12)
    with pytest.raises(rkhs.Error, match="expert"):
        rkhs.run_reward_updates(mdp, g_star=0.0)  # no expert occupancy
    with pytest.raises(rkhs.Error, match="rule"):
        rkhs.run_reward_updates(mdp.with_soft_optimal_expert(), rule="newton")


def test_irl_tabular_equals_the_program_bit_for_bit(tmp_path):
    mdp = rkhs.TabularMdp.garnet(num_states=5, num_actions=2, seed=9).with_soft_optimal_expert()
    case = tmp_path / "case.json"
    mdp.save_json(str(case))
    p = run_rkhs("irl", "tabular", "--case", case)
    assert p.returncode == 0, p.stderr
    ref = json.loads(p.stdout)
    back = rkhs.TabularMdp.load_json(str(case))
    # the program's soft solve: policy iteration to 1e-13 (cmd_irl.cpp's SoftArgs defaults)
    e = rkhs.evaluate_dual(back, back.theta, soft__method="policy-iteration", soft__tolerance=1e-13)
    assert np.array_equal(e["v"], np.array(ref["V"]))
    assert np.array_equal(e["q"], np.array(ref["Q"]))
    assert np.array_equal(e["policy"], np.array(ref["policy"]))
    assert np.array_equal(e["occupancy"], np.array(ref["occupancy"]))
    assert e["dual"] == ref["dual"] and np.array_equal(e["gradient"], np.array(ref["gradient"]))


def test_mdp_validation_names_the_field():
    P = np.array([[0.5, 0.4], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])  # row (0, 0) sums to 0.9
    with pytest.raises(rkhs.Error, match="transitions"):
        rkhs.TabularMdp(P, num_actions=2, initial=np.array([0.5, 0.5]))
    with pytest.raises(rkhs.Error, match="multiple of num_actions"):
        rkhs.TabularMdp(np.eye(3), num_actions=2, initial=np.ones(3) / 3)
