"""Kernels, Gram matrices and fixed-point KRR from Python: against NumPy closed forms, against the
rkhs program's output for the same data (bit for bit), zero-copy where promised, errors."""
import json

import numpy as np
import pytest

import rkhs
from conftest import cartpole_like_transitions, run_rkhs


def gaussian_gram(X, Y, h):
    d2 = ((X[:, None, :] - Y[None, :, :]) ** 2).sum(-1)
    return np.exp(-d2 / (2 * h * h))


def test_gram_matches_numpy_closed_form():
    g = np.random.default_rng(1)
    X, Y = g.normal(size=(50, 3)), g.normal(size=(40, 3))
    G = rkhs.Kernel("gaussian", bandwidth=0.7).gram(X, Y)
    assert G.shape == (50, 40) and G.dtype == np.float64 and G.flags["F_CONTIGUOUS"]
    # The C++ Gram goes through |x|^2 + |y|^2 - 2 x.y (one GEMM): round-off ~1e-15 relative to
    # the O(1) squared distances, hence 1e-12.
    np.testing.assert_allclose(G, gaussian_gram(X, Y, 0.7), rtol=0, atol=1e-12)
    m = rkhs.Kernel("matern32", bandwidth=1.3)
    r = np.sqrt(((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)) / 1.3
    np.testing.assert_allclose(m.gram(X), (1 + np.sqrt(3) * r) * np.exp(-np.sqrt(3) * r), atol=1e-7)
    # k(x, y) pointwise equals the Gram entry
    assert abs(m(X[0], X[1]) - m.gram(X)[0, 1]) < 1e-7


def test_gram_output_written_in_place_and_fortran_inputs_not_copied():
    g = np.random.default_rng(2)
    X = np.asfortranarray(g.normal(size=(30, 2)))
    out = np.empty((30, 30), order="F")
    G = rkhs.Kernel().gram(X, out=out)
    assert G.ctypes.data == out.ctypes.data  # the result is `out` itself
    np.testing.assert_allclose(out, gaussian_gram(X, X, 1.0), atol=1e-12)
    # A Fortran-ordered float64 matrix reaches C++ at its own address (no copy); a C-ordered one
    # with more than one column is converted (a copy).
    assert rkhs._rkhs._input_address(X) == X.ctypes.data
    C = np.ascontiguousarray(X)
    assert rkhs._rkhs._input_address(C) != C.ctypes.data
    with pytest.raises(rkhs.Error, match="Fortran-ordered"):
        rkhs.Kernel().gram(X, out=np.empty((30, 30)))  # C order refused, not silently copied
    with pytest.raises(rkhs.Error, match=r"shape \(30, 29\)"):
        rkhs.Kernel().gram(X, out=np.empty((30, 29), order="F"))


def test_kernel_errors_name_the_field():
    with pytest.raises(rkhs.Error, match="bandwidth = -1: must be > 0"):
        rkhs.Kernel("gaussian", bandwidth=-1.0)
    with pytest.raises(rkhs.Error, match="type.*'sinc'"):
        rkhs.Kernel("sinc")
    with pytest.raises(rkhs.Error, match="unknown option 'bandwith'"):
        rkhs.Kernel(bandwith=1.0)
    with pytest.raises(ValueError):  # rkhs.Error is a ValueError
        rkhs.Kernel(ntk_depth=0)


def numpy_fixed_point(data, h, lam, gamma):
    """beta = (K + lambda n I - gamma C)^-1 r with the sampled next action, built in NumPy."""
    S, A, S2, A2 = data.states, data.actions, data.next_states, data.next_actions
    n = len(data)
    same = A[:, None] == A[None, :]
    K = gaussian_gram(S, S, h) * same
    C = gaussian_gram(S2, S, h) * (A2[:, None] == A[None, :]) * (1 - data.done)[:, None]
    return np.linalg.solve(K + lam * n * np.eye(n) - gamma * C, data.rewards), K


def test_fit_q_matches_numpy_solve():
    data = cartpole_like_transitions(300, seed=3)
    krr = rkhs.fit_q(data, kernel=rkhs.Kernel(bandwidth=1.5), lambda_=1e-3, gamma=0.9)
    rep = krr.report
    assert rep.termination == "converged" and rep.converged and rep.solver == "lu"
    beta, K = numpy_fixed_point(data, 1.5, 1e-3, 0.9)
    q_np = K @ beta
    # cond(system) here is ~1e3: LU solutions agree to ~cond * 1e-16; 1e-9 leaves a margin.
    np.testing.assert_allclose(krr.predict(data.states, data.actions), q_np, rtol=0, atol=1e-9)
    qa = krr.predict_all_actions(data.states)
    assert qa.shape == (300, 2)
    np.testing.assert_allclose(qa[np.arange(300), data.actions], q_np, atol=1e-9)
    assert krr.rkhs_norm() == pytest.approx(np.sqrt(beta @ K @ beta), rel=1e-8)


def test_fit_q_equals_the_program_bit_for_bit(tmp_path):
    data = cartpole_like_transitions(400, seed=4, probs=True)
    csv = tmp_path / "d.csv"
    rkhs.write_transitions_csv(str(csv), data)
    out = tmp_path / "fit.json"
    p = run_rkhs("fit-q", "--data", csv, "--standardize", "--lambda", "1e-3", "--gamma", "0.95",
                 "--solver", "gmres", "--kernel", "matern52", "--bandwidth", "2", "--output", out)
    assert p.returncode == 0, p.stderr
    ref = json.loads(out.read_text())
    krr = rkhs.fit_q(str(csv), kernel={"type": "matern52", "bandwidth": 2.0}, standardize=True,
                     lambda_=1e-3, gamma=0.95, solver="gmres")
    assert krr.options["next_action"] == "expected"  # auto: the file has pi columns
    assert krr.report.iterations == ref["iterations"]
    assert np.array_equal(krr.coefficients, np.array(ref["beta"]))
    assert np.array_equal(krr.predict(data.states, data.actions), np.array(ref["q_hat"]))


def test_solver_failure_is_a_report_not_an_exception():
    data = cartpole_like_transitions(200, seed=5)
    refused = rkhs.FixedPointKrr()
    with pytest.raises(rkhs.Error, match="next_action_probs: missing"):
        refused.fit(data, rkhs.Kernel())  # expected form (default) without pi(.|s')
    with pytest.raises(rkhs.Error, match="not fitted"):
        refused.predict(data.states, data.actions)  # a fit that threw leaves it unfitted
    krr = rkhs.FixedPointKrr(solver="lu", max_condition=1.5, next_action="sampled")
    rep = krr.fit(data, rkhs.Kernel())
    assert rep.termination == "refused-ill-conditioned" and not rep.converged
    assert "condition" in rep.message
    with pytest.raises(rkhs.Error, match="did not converge"):
        krr.predict(data.states, data.actions)
    rep = rkhs.FixedPointKrr(solver="gmres", max_iterations=2, next_action="sampled").fit(
        data, rkhs.Kernel())
    assert rep.termination == "max-iterations" and rep.iterations == 2
    d = rep.to_dict()
    assert d["termination"] == "max-iterations" and d["solver"] == "gmres"


def test_krr_option_errors_name_the_key():
    with pytest.raises(rkhs.Error, match="gamma = 1.5"):
        rkhs.FixedPointKrr(gamma=1.5)
    with pytest.raises(rkhs.Error, match="solver.*'cholesky'"):
        rkhs.FixedPointKrr({"solver": "cholesky"})
    with pytest.raises(rkhs.Error, match="max_iterations"):
        rkhs.FixedPointKrr(max_iterations="many")
    with pytest.raises(rkhs.Error, match="actions"):
        rkhs.Transitions(np.zeros((3, 2)), [0, 1], [0.0, 0.0, 0.0], np.zeros((3, 2)), [0, 0, 0])


def test_transitions_roundtrip_and_views(tmp_path):
    data = cartpole_like_transitions(50, seed=6, probs=True)
    path = tmp_path / "t.csv"
    rkhs.write_transitions_csv(str(path), data)
    back = rkhs.read_transitions_csv(str(path))
    assert len(back) == 50 and back.num_actions == 2 and back.dim == 4
    for name in ("states", "rewards", "next_states", "done", "next_action_probs"):
        assert np.array_equal(getattr(back, name), getattr(data, name)), name
    assert not data.states.flags["WRITEABLE"]  # read-only views of the C++ storage


def test_docstrings_list_every_schema_field():
    for group, doc in (("krr", rkhs.FixedPointKrr.__doc__), ("kernel", rkhs.Kernel.__doc__),
                       ("ppo", rkhs.RkhsPpo.__doc__), ("env", rkhs.make.__doc__),
                       ("reward_update", rkhs.run_reward_updates.__doc__)):
        fields = rkhs.option_fields(group)
        assert fields, group
        for f in fields:
            assert f["key"] in doc, (group, f["key"])
            assert f["description"] in doc, (group, f["key"])
    assert rkhs.defaults("krr")["lambda"] == 1e-3


def test_single_precision_matrix_free_reports_both_residuals():
    data = cartpole_like_transitions(500, seed=8)
    lu = rkhs.fit_q(data, lambda_=1e-2, gamma=0.9)
    single = rkhs.fit_q(data, lambda_=1e-2, gamma=0.9, solver="gmres", matrix_free=True,
                        matrix_free_precision="single", tolerance=1e-10)
    rep = single.report
    assert rep.converged and rep.relative_residual <= 1e-10
    assert np.isfinite(rep.single_precision_residual) and np.isnan(lu.report.single_precision_residual)
    # cond(system) ~1e2 here: the 1e-10 residual bounds the coefficient error by ~1e-8
    np.testing.assert_allclose(single.coefficients, lu.coefficients, rtol=0,
                               atol=1e-7 * np.abs(lu.coefficients).max())
    with pytest.raises(rkhs.Error, match="matrix_free_precision = single"):
        rkhs.fit_q(data, matrix_free_precision="single")  # lu: no matrix-free products


def test_nystrom_preconditioner_is_an_option_and_reported():
    data = cartpole_like_transitions(500, seed=9)
    lu = rkhs.fit_q(data, lambda_=1e-2, gamma=0.9)
    pre = rkhs.fit_q(data, lambda_=1e-2, gamma=0.9, solver="gmres", matrix_free=True,
                     preconditioner="nystrom", landmarks=50, tolerance=1e-10)
    rep = pre.report
    assert rep.converged and rep.preconditioner == "nystrom" and rep.landmarks == 50
    assert rep.preconditioner_applies > 0 and rep.preconditioner_seconds > 0
    assert lu.report.preconditioner == ""  # lu takes none
    # cond(system) ~1e2: the 1e-10 residual bounds the coefficient error by ~1e-8
    np.testing.assert_allclose(pre.coefficients, lu.coefficients, rtol=0,
                               atol=1e-7 * np.abs(lu.coefficients).max())
    with pytest.raises(rkhs.Error, match="preconditioner = nystrom"):
        rkhs.fit_q(data, preconditioner="nystrom")  # lu: no preconditioner


def test_transitions_refuse_actions_that_are_not_ints():
    """Hardening, item 9: 2**40 was stored as 0 and 1.5 as 1."""
    s = np.zeros((5, 2))
    args = ([0.0] * 5, s, [0.0] * 5)
    with pytest.raises(rkhs.Error, match=r"actions\[2\] = 1099511627776: must be in \[0, "):
        rkhs.Transitions(s, np.array([0, 1, 2**40, 0, 1]), *args)
    with pytest.raises(rkhs.Error, match=r"actions\[1\] = 1.5: not an integer"):
        rkhs.Transitions(s, np.array([0, 1.5, 1, 0, 1]), *args)
    with pytest.raises(rkhs.Error, match=r"next_actions\[0\] = -1"):
        rkhs.Transitions(s, [0, 1, 1, 0, 1], *args, next_actions=[-1, 0, 0, 0, 0])
    t = rkhs.Transitions(s, np.array([0.0, 1.0, 1.0, 0.0, 1.0]), *args)
    assert list(t.actions) == [0, 1, 1, 0, 1]


def test_argument_errors_name_the_argument():
    """Hardening, items 16 and 18."""
    with pytest.raises(rkhs.Error, match=r"data = 42: expected an rkhs.Transitions"):
        rkhs.fit_q(42)
    with pytest.raises(rkhs.Error, match=r"max_iterations = '4': expected an integer"):
        rkhs.FixedPointKrr(max_iterations="4")
    with pytest.raises(rkhs.Error, match=r"lambda = 'x': expected a number"):
        rkhs.FixedPointKrr(lambda_="x")
