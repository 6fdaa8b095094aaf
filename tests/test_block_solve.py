"""The blocked LDLᵀ substitution of the coupled engine's full tract step, and that step.

Checked against SciPy's banded solver on random symmetric positive definite tridiagonal
systems, including the CN matrix of the bundled tract, for block lengths that do and do not
divide the size; the full step (compiled, and in NumPy on columns) against the general one.
"""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_banded

from casvoice.engines.tract_step import (
    TRACT_METHODS,
    block_gains,
    block_solve,
    tract_inputs,
    tract_step,
)
from casvoice.errors import ParameterError
from casvoice.presets import get_preset
from casvoice.tract.fem import cn_matrices, ldl_factor
from casvoice.tract.steps import FullStep, check_tract_method, get_tract_method


def _solve(d, e, r, b):
    D, l = ldl_factor(d, e)
    g_fwd, g_bwd = block_gains(l, b)
    n = len(d)
    R = ca.SX.sym("r", n)
    x = block_solve([R[i] for i in range(n)], 1 / D, l, g_fwd, g_bwd, b)
    return np.array(ca.Function("f", [R], [ca.vertcat(*x)])(r)).ravel()


def _banded(d, e):
    ab = np.zeros((3, len(d)))
    ab[0, 1:], ab[1], ab[2, :-1] = e, d, e
    return ab


@settings(max_examples=40, deadline=None)
@given(n=st.integers(2, 40), b=st.integers(1, 9), seed=st.integers(0, 2**31))
def test_block_solve_matches_banded_solver(n, b, seed):
    rng = np.random.default_rng(seed)
    e = rng.uniform(-1, 1, n - 1)
    d = np.abs(np.concatenate([[0], e])) + np.abs(np.concatenate([e, [0]])) + rng.uniform(0.01, 2, n)
    r = rng.normal(size=n)
    x = _solve(d, e, r, b)
    ref = solve_banded((1, 1), _banded(d, e), r)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-11 * np.max(np.abs(ref)))


@pytest.mark.parametrize("b", [1, 2, 4, 7])
def test_block_solve_on_the_tract_matrix(b):
    """The full-step matrix of (3.19) for oe, N = 100, Δt = 2e-5: |l| close to 1, the case
    with |l| up to 0.88, so that
    products of −l over a block decay slowly."""
    a = get_preset("feedback").system().arrays
    d, e, _, _ = cn_matrices(2e-5, a)
    r = np.random.default_rng(1).normal(size=len(d))
    x = _solve(d, e, r, b)
    ref = solve_banded((1, 1), _banded(d, e), r)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


@pytest.mark.parametrize("method", TRACT_METHODS)
def test_full_tract_step_equals_the_general_step(method):
    """The coupled engine's full step on the carried (ξ, σ = μ + (2ρ/Δt)ξ) with precomputed
    factors (and, for TR-BDF2, the stages' own carried variable) against the textbook step
    of :mod:`casvoice.tract.fem` on (ξ, μ), NumPy, at random states and loads."""
    system = get_preset("feedback").system()
    n, dt = system.n_elements + 1, 2e-5
    q = tract_inputs(system, dt, method)
    xi, sig = ca.SX.sym("xi", n), ca.SX.sym("sigma", n)
    v0, v1 = ca.SX.sym("v0"), ca.SX.sym("v1")
    outs = [tract_step(xi, sig, v0, v1, dt, q, n, factored, method) for factored in (True, False)]
    f = ca.Function("f", [xi, sig, v0, v1], [*outs[0], *outs[1]])
    rng = np.random.default_rng(3)
    x0, m0 = rng.normal(size=n) * 1e-4, rng.normal(size=n) * 100
    c = 2 * system.arrays.rho / dt
    res = [np.array(r).ravel() for r in f(x0, m0 + c * x0, 0.3, 0.8)]
    x_ref, m_ref = get_tract_method(method).step(x0, m0, 0.3, 0.8, dt, system.arrays)
    for xi_n, sig_n, mu_ends in (res[:3], res[3:]):
        np.testing.assert_allclose(xi_n, x_ref, rtol=0, atol=1e-10 * np.abs(x_ref).max())
        mu_n = sig_n - c * xi_n
        np.testing.assert_allclose(mu_n, m_ref, rtol=0, atol=1e-9 * np.abs(m_ref).max())
        np.testing.assert_allclose(mu_ends, m_ref[[0, -1]], rtol=0,
                                   atol=1e-9 * np.abs(m_ref).max())


@pytest.mark.parametrize("method", TRACT_METHODS)
def test_numpy_full_step_on_columns_equals_the_general_step(method):
    """The full step in NumPy (the periodic orbits' map and its tangent), three states at
    once as the columns of (n, 3) blocks, against the general step on each state alone."""
    system = get_preset("feedback").system()
    n, dt = system.n_elements + 1, 2e-5
    step = FullStep(system.arrays, dt, method)
    c = 2 * system.arrays.rho / dt
    assert step.c == c
    rng = np.random.default_rng(4)
    X, Mu = rng.normal(size=(n, 3)) * 1e-4, rng.normal(size=(n, 3)) * 100
    v0, v1 = np.array([0.3, -0.1, 0.0]), np.array([0.8, 0.2, 0.5])
    xi_n, sig_n = step.step(X, Mu + c * X, v0, v1)
    assert xi_n.shape == sig_n.shape == (n, 3)
    for k in range(3):
        x_ref, m_ref = get_tract_method(method).step(X[:, k], Mu[:, k], v0[k], v1[k], dt,
                                                     system.arrays)
        np.testing.assert_allclose(xi_n[:, k], x_ref, rtol=0, atol=1e-10 * np.abs(x_ref).max())
        np.testing.assert_allclose(sig_n[:, k] - c * xi_n[:, k], m_ref, rtol=0,
                                   atol=1e-9 * np.abs(m_ref).max())


def test_tract_methods_by_name():
    """The names users pass find the objects; another name is refused with the choices."""
    for name in TRACT_METHODS:
        m = get_tract_method(name)
        assert m.name == name and get_tract_method(m) is m
    assert get_tract_method("trbdf2").factor_step(2e-5) == pytest.approx((2 - 2**0.5) * 2e-5)
    assert get_tract_method("cn").factor_step(2e-5) == 2e-5
    with pytest.raises(ParameterError, match=r"unknown tract method 'be'.*\('cn', 'trbdf2'\)"):
        check_tract_method("be")
