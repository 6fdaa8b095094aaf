"""Webster FEM: assembly against brute-force quadrature, Crank–Nicolson energy identities,
temporal order, and the NumPy/CasADi paths against each other (the steps: casvoice.tract.steps)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from casvoice.tract import fem
from casvoice.tract.geometry import TractGeometry, uniform
from casvoice.tract.steps import CN, TR_BDF2

RHO, C = 1.2, 343.0


def _random_tube(n_el=12, seed=0):
    rng = np.random.default_rng(seed)
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.02, n_el))])
    area = rng.uniform(1e-5, 5e-4, n_el + 1)
    sig = 1 + rng.uniform(0, 0.2, n_el + 1)
    return s, area, sig


def _no_mean(mu, system):
    """Remove the M-weighted mean of μ: a mean pressure makes ξ grow linearly (the K null
    space), which only costs digits in ξⁿ − ξⁿ⁻¹, not energy."""
    a = system.arrays
    ones = np.ones_like(mu)
    m1 = fem.tri_matvec(a.m_diag, a.m_off, ones)
    return mu - (m1 @ mu) / (m1 @ ones)


def test_assembly_matches_quadrature_of_hat_functions():
    """M_ij = 1/(2ρc²) ∫ v_i v_j α, K_ij = ½ ∫ v_i' v_j' A with α, A piecewise linear,
    integrated by a fine midpoint rule on the continuous functions (independent of the
    element formulas)."""
    s, area, sig = _random_tube()
    a = fem.assemble(s, area, sig, 0.06, RHO, C)
    n = len(s)
    M, K = np.zeros((n, n)), np.zeros((n, n))
    for e in range(n - 1):
        # Midpoint rule with 4000 cells on the element (hats evaluated by interpolation).
        x = np.linspace(s[e], s[e + 1], 4001)
        xm, dx = 0.5 * (x[1:] + x[:-1]), np.diff(x)
        alpha, A = np.interp(xm, s, area * sig), np.interp(xm, s, area)
        hats = [np.interp(xm, s, np.eye(n)[i]) for i in (e, e + 1)]
        slopes = [np.diff(np.interp(x, s, np.eye(n)[i])) / dx for i in (e, e + 1)]
        for i in range(2):
            for j in range(2):
                M[e + i, e + j] += np.sum(hats[i] * hats[j] * alpha * dx) / (2 * RHO * C**2)
                K[e + i, e + j] += 0.5 * np.sum(slopes[i] * slopes[j] * A * dx)
    Md = np.diag(a.m_diag) + np.diag(a.m_off, 1) + np.diag(a.m_off, -1)
    Kd = np.diag(a.k_diag) + np.diag(a.k_off, 1) + np.diag(a.k_off, -1)
    assert np.allclose(Md, M, rtol=1e-6, atol=1e-9 * np.abs(M).max())
    assert np.allclose(Kd, K, rtol=1e-9, atol=1e-12 * np.abs(K).max())
    # Resistance at the mouth only, (3.18).
    assert np.all(a.r_diag[:-1] == 0)
    assert a.r_diag[-1] == pytest.approx(area[-1] / (2 * 0.06 * RHO * C))


def test_K_annihilates_constants_and_M_integrates_alpha():
    s, area, sig = _random_tube(seed=3)
    a = fem.assemble(s, area, sig, 0.06, RHO, C)
    ones = np.ones(len(s))
    assert np.max(np.abs(fem.tri_matvec(a.k_diag, a.k_off, ones))) < 1e-12 * a.k_diag.max()
    # 1ᵀ M 1 = ∫ α ds / (2ρc²) (trapezoid is exact for linear α).
    total = ones @ fem.tri_matvec(a.m_diag, a.m_off, ones)
    assert total == pytest.approx(np.trapezoid(area * sig, s) / (2 * RHO * C**2), rel=1e-12)


def test_ldl_numpy_and_casadi_solve_spd_tridiagonal():
    rng = np.random.default_rng(1)
    n = 30
    e = rng.uniform(-1, 1, n - 1)
    d = np.abs(np.concatenate([[0], e])) + np.abs(np.concatenate([e, [0]])) + rng.uniform(1, 2, n)
    b = rng.standard_normal(n)
    T = np.diag(d) + np.diag(e, 1) + np.diag(e, -1)
    x_ref = np.linalg.solve(T, b)
    assert np.allclose(fem.ldl_solve(*fem.ldl_factor(d, e), b), x_ref, rtol=1e-12)
    ds, es, bs = ca.SX.sym("d", n), ca.SX.sym("e", n - 1), ca.SX.sym("b", n)
    f = ca.Function("f", [ds, es, bs], [fem.ldl_solve(*fem.ldl_factor(ds, es), bs)])
    assert np.allclose(np.array(f(d, e, b)).ravel(), x_ref, rtol=1e-12)


def test_lossless_cn_conserves_energy_over_1e5_steps():
    """R = 0 (θ = ∞), no input: E = μᵀMμ + ρξᵀKξ is invariant under CN (to rounding)."""
    g = TractGeometry([0, 0.05, 0.12, 0.17], [2e-4, 4e-4, 1e-4, 3e-4], curvature=[0, 20, 10, 0])
    system = fem.tract_system(g, 100, theta=np.inf)
    rng = np.random.default_rng(2)
    xi, mu = rng.standard_normal(101) * 1e-2, _no_mean(rng.standard_normal(101), system)
    e0 = fem.energy(xi, mu, system.arrays)
    step = CN.stepper(system.arrays, 2e-5)
    for _ in range(100_000):
        xi, mu = step(xi, mu)
    drift = abs(fem.energy(xi, mu, system.arrays) / e0 - 1)
    assert drift < 1e-11


def test_resistive_cn_energy_decays_by_dissipated_work_with_variable_dt():
    """Eⁿ − Eⁿ⁻¹ = 2Δt(μ̄₁ b̄₁ − μ̄ᵀRμ̄) exactly, for random steps and a random input."""
    system = fem.tract_system(uniform(0.17, 3e-4), 60, theta=0.06)
    a = system.arrays
    rng = np.random.default_rng(4)
    xi, mu = np.zeros(61), rng.standard_normal(61)
    vo_prev = 0.0
    e_prev = fem.energy(xi, mu, a)
    worst = 0.0
    for _ in range(400):
        dt = rng.uniform(2e-6, 4e-5)
        vo = rng.uniform(0, 2.0)
        xi_n, mu_n = CN.step(xi, mu, vo_prev, vo, dt, a)
        supplied, dissipated = fem.step_work(mu, mu_n, vo_prev, vo, dt, a)
        e_new = fem.energy(xi_n, mu_n, a)
        worst = max(worst, abs(e_new - e_prev - supplied + dissipated) / max(e_prev, e_new))
        xi, mu, vo_prev, e_prev = xi_n, mu_n, vo, e_new
    assert worst < 1e-11
    # Without input, the energy decreases monotonically.
    es = [fem.energy(xi, mu, a)]
    step = CN.stepper(a, 2e-5)
    for _ in range(200):
        xi, mu = step(xi, mu)
        es.append(fem.energy(xi, mu, a))
    assert np.all(np.diff(es) <= 1e-15 * es[0])


def test_cn_is_second_order_in_time():
    """Free oscillation of a closed–closed eigenmode, μ(t) = v cos ωt, ξ = v sin(ωt)/(ρω):
    the CN error at t = T shrinks 4× when Δt halves."""
    system = fem.tract_system(uniform(0.17, 3e-4), 40, theta=np.inf)
    M, K, _ = system.dense()
    w2, vec = sla.eigh(K, RHO * M)
    w, v = np.sqrt(w2[2]), vec[:, 2]
    T = 2.3e-3
    errs = []
    for n in (200, 400, 800):
        dt = T / n
        xi, mu = np.zeros(41), v.copy()
        step = CN.stepper(system.arrays, dt)
        for _ in range(n):
            xi, mu = step(xi, mu)
        errs.append(np.max(np.abs(mu - v * np.cos(w * T))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 2) < 0.1), orders


def _trbdf2_amplification(y):
    """|R(iy)| of TR-BDF2 (γ = 2 − √2) on y' = iωy, y = ωΔt: its definition, a trapezoidal
    stage over γΔt then BDF2 (Bank et al. 1985), evaluated in complex arithmetic."""
    g = 2 - np.sqrt(2)
    z = 1j * y
    stage = (1 + g * z / 2) / (1 - g * z / 2)
    return abs((stage - (1 - g) ** 2) / (g * (2 - g)) / (1 - (1 - g) / (2 - g) * z))


def _free_mode(k, dt, steps, method):
    """Closed–closed uniform tube started in its k-th eigenmode (μ = v, ξ = 0)."""
    system = fem.tract_system(uniform(0.17, 3e-4), 40, theta=np.inf)
    M, K, _ = system.dense()
    w2, vec = sla.eigh(K, RHO * M)
    w, v = np.sqrt(w2[k]), vec[:, k]
    xi, mu = np.zeros(41), v.copy()
    for _ in range(steps):
        xi, mu = method(xi, mu, 0.0, 0.0, dt, system.arrays)
    return w, v, xi, mu, system


def test_trbdf2_is_second_order_in_time():
    """The same free oscillation as for CN: the TR-BDF2 error shrinks 4× when Δt halves."""
    T, errs = 2.3e-3, []
    for n in (200, 400, 800):
        w, v, xi, mu, _ = _free_mode(2, T / n, n, TR_BDF2.step)
        errs.append(np.max(np.abs(mu - v * np.cos(w * T))))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 2) < 0.1), orders


@pytest.mark.parametrize("k", [3, 39])
def test_trbdf2_damps_each_mode_by_its_stability_function(k):
    """An eigenmode's energy after one step is |R(iωΔt)|² times its start, R the method's
    stability function: ~1 − 1e-5 for a resolved mode (k = 3, ωΔt ≈ 0.5), ≈ 0.03 for the
    highest mode of the grid (ωΔt ≈ 25), which Crank–Nicolson would keep at modulus one."""
    dt = 2e-5
    w, v, xi, mu, system = _free_mode(k, dt, 1, TR_BDF2.step)
    ratio = fem.energy(xi, mu, system.arrays) / fem.energy(np.zeros(41), v, system.arrays)
    np.testing.assert_allclose(ratio, _trbdf2_amplification(w * dt) ** 2, rtol=1e-9)
    _, _, xi_cn, mu_cn, _ = _free_mode(k, dt, 1, CN.step)
    ratio_cn = fem.energy(xi_cn, mu_cn, system.arrays) / fem.energy(np.zeros(41), v, system.arrays)
    assert abs(ratio_cn - 1) < 1e-12
    assert ratio < (0.1 if w * dt > 10 else 1)


def test_trbdf2_driven_tract_is_second_order():
    """A radiating tube driven at the glottis by a smooth v_o(t): the load enters both stages
    (v_o interpolated to t + γΔt, then v_o at t + Δt); the largest error of μ over the run,
    against a 16× finer run, falls 4× per halving. The drive has no mean, since a mean
    pressure makes ξ grow along K's null space and costs digits in μⁿ = c(ξⁿ − ξ̂)."""
    system = fem.tract_system(uniform(0.17, 3e-4), 20)
    T = 4e-3

    def run(n):
        dt, out = T / n, []
        xi, mu = np.zeros(21), np.zeros(21)
        v = lambda t: np.sin(2 * np.pi * 500 * t) ** 3  # noqa: E731
        for k in range(n):
            xi, mu = TR_BDF2.step(xi, mu, v(k * dt), v((k + 1) * dt), dt, system.arrays)
            if (k + 1) % (n // 100) == 0:
                out.append(mu)
        return np.array(out)

    ref = run(6400)
    errs = [np.max(np.abs(run(n) - ref)) for n in (200, 400)]
    assert abs(np.log2(errs[0] / errs[1]) - 2) < 0.1, errs


def _dense_cn(xi, mu, vo_prev, vo_new, dt, system):
    """(3.19) as printed, with dense M, K, R and NumPy's dense solver: (Δt/2 K + 2ρ/Δt M + ρR)ξⁿ
    = (−Δt/2 K + 2ρ/Δt M + ρR)ξⁿ⁻¹ + 2Mμⁿ⁻¹ + Δt b̄, μⁿ = 2ρ/Δt (ξⁿ − ξⁿ⁻¹) − μⁿ⁻¹."""
    M, K, R = system.dense()
    rho = system.rho
    b = np.zeros(len(xi))
    b[0] = system.arrays.a_inlet * (vo_prev + vo_new) / 2 / 2  # b_1 = A(0) v̄_o/2
    lhs = dt / 2 * K + 2 * rho / dt * M + rho * R
    rhs = (-dt / 2 * K + 2 * rho / dt * M + rho * R) @ xi + 2 * M @ mu + dt * b
    xi_new = np.linalg.solve(lhs, rhs)
    return xi_new, 2 * rho / dt * (xi_new - xi) - mu


def test_cn_step_and_stepper_solve_3_19_as_printed():
    """The generic step (factorising each call) and the stepper (factors cached for its Δt)
    both equal the dense solve of (3.19)."""
    system = fem.tract_system(uniform(0.2, 2e-4), 30)
    rng = np.random.default_rng(5)
    xi, mu = rng.standard_normal(31) * 1e-3, rng.standard_normal(31)
    x_ref, m_ref = _dense_cn(xi, mu, 0.3, 0.7, 1.7e-5, system)
    for x, m in (CN.step(xi, mu, 0.3, 0.7, 1.7e-5, system.arrays),
                 CN.stepper(system.arrays, 1.7e-5)(xi, mu, 0.3, 0.7)):
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * np.abs(x_ref).max())
        np.testing.assert_allclose(m, m_ref, rtol=0, atol=1e-9 * np.abs(m_ref).max())


def _casadi_cn_step(n):
    """CN.step as a casadi.Function with the system arrays as inputs (any Δt)."""
    xi, mu, v0, v1, dt = (ca.SX.sym(k, m) for k, m in
                          (("xi", n + 1), ("mu", n + 1), ("v0", 1), ("v1", 1), ("dt", 1)))
    arr = fem.TractArrays(*(ca.SX.sym(f, k) for f, k in zip(
        fem.TractArrays._fields, (n + 1, n, n + 1, n, n + 1, 1, 1, 1), strict=True)))
    return ca.Function("cn", [xi, mu, v0, v1, dt, *arr], list(CN.step(xi, mu, v0, v1, dt, arr)))


def test_casadi_functions_match_numpy_and_are_reused_across_lengths():
    n = 50
    assemble_f = fem.casadi_assembly(n)
    step_f = _casadi_cn_step(n)
    rng = np.random.default_rng(6)
    for length in (0.17, 0.45):
        g = TractGeometry([0, length / 3, length], [1e-5, 3e-4, 2e-4], curvature=[0, 15, 0])
        system = fem.tract_system(g, n)
        nod = g.nodal(n)
        out = assemble_f(nod.s, nod.area, nod.sigma_inv2, 0.06, RHO, C)
        for got, ref in zip(out, system.arrays[:5], strict=True):
            assert np.allclose(np.array(got).ravel(), ref, rtol=1e-13, atol=0)
        xi, mu = rng.standard_normal(n + 1), rng.standard_normal(n + 1)
        for dt in (2e-5, 3.3e-6):
            x_ref, m_ref = CN.step(xi, mu, 0.2, 0.5, dt, system.arrays)
            x_c, m_c = step_f(xi, mu, 0.2, 0.5, dt, *system.arrays)
            assert np.allclose(np.array(x_c).ravel(), x_ref, rtol=1e-11)
            assert np.allclose(np.array(m_c).ravel(), m_ref, rtol=1e-9,
                               atol=1e-12 * np.abs(m_ref).max())


def test_casadi_step_mapaccum_energy():
    """The SX step embedded in a mapaccum (as the coupled engine will) conserves energy."""
    n = 20
    system = fem.tract_system(uniform(0.17, 3e-4), n, theta=np.inf)
    a = system.arrays
    step_f = _casadi_cn_step(n)
    x = ca.SX.sym("x", 2 * (n + 1))
    xn, mn = step_f(x[: n + 1], x[n + 1:], 0, 0, 2e-5, *a)
    F = ca.Function("F", [x], [ca.vertcat(xn, mn)]).mapaccum(5000)
    rng = np.random.default_rng(7)
    x0 = np.concatenate([np.zeros(n + 1), _no_mean(rng.standard_normal(n + 1), system)])
    traj = np.array(F(x0))
    final = traj[:, -1]
    e0 = fem.energy(x0[: n + 1], x0[n + 1:], a)
    assert abs(fem.energy(final[: n + 1], final[n + 1:], a) / e0 - 1) < 1e-11


def test_the_old_step_names_warn_and_still_step():
    """fem.cn_step, trbdf2_step, CNStepper and casadi_cn_step stay for one release: each
    warns, naming its replacement, and steps as (3.19) (TR-BDF2: as its replacement)."""
    system = fem.tract_system(uniform(0.2, 2e-4), 12)
    a, dt = system.arrays, 1.3e-5
    rng = np.random.default_rng(8)
    xi, mu = rng.standard_normal(13) * 1e-3, rng.standard_normal(13)
    x_ref, m_ref = _dense_cn(xi, mu, 0.3, 0.7, dt, system)
    with pytest.warns(DeprecationWarning, match="casvoice.tract.CN.step"):
        got = [fem.cn_step(xi, mu, 0.3, 0.7, dt, a)]
    with pytest.warns(DeprecationWarning, match=r"CN.stepper\(arrays, dt\)"):
        got.append(fem.CNStepper(a, dt)(xi, mu, 0.3, 0.7))
    with pytest.warns(DeprecationWarning, match="CN.step"):
        f = fem.casadi_cn_step(12)
    got.append([np.array(r).ravel() for r in f(xi, mu, 0.3, 0.7, dt, *a)])
    for x, m in got:
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-12 * np.abs(x_ref).max())
        np.testing.assert_allclose(m, m_ref, rtol=0, atol=1e-9 * np.abs(m_ref).max())
    with pytest.warns(DeprecationWarning, match="casvoice.tract.TR_BDF2.step"):
        x, m = fem.trbdf2_step(xi, mu, 0.3, 0.7, dt, a)
    x_new, m_new = TR_BDF2.step(xi, mu, 0.3, 0.7, dt, a)
    assert np.array_equal(x, x_new) and np.array_equal(m, m_new)


def test_outputs_and_simulate_shapes():
    system = fem.tract_system(uniform(0.17, 3e-4), 20)
    out = fem.simulate(system, np.ones(50), 2e-5, energy_every=10)
    assert out.p_c.shape == (50,) and np.isnan(out.energy[1])
    o = fem.outputs(out.xi, out.mu, system.arrays)
    assert o["p_mouth"] == out.p_mouth[-1]
    # A steady inflow raises the supraglottal pressure (p_c > 0 after the onset).
    assert out.p_c[5] > 0


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    areas=st.lists(st.floats(1e-6, 1e-3), min_size=3, max_size=8),
    eta=st.floats(0.0, 0.9),
    theta=st.floats(0.01, 2.0),
    dt=st.floats(1e-7, 1e-4),
    vo=st.floats(-3.0, 3.0),
)
def test_energy_identity_holds_for_random_tubes(areas, eta, theta, dt, vo):
    """Property: for any tube, θ, Δt and input, one CN step changes E by exactly the
    supplied minus the dissipated work."""
    s = np.linspace(0, 0.2, len(areas))
    kappa = eta / np.sqrt(np.max(areas) / np.pi)
    g = TractGeometry(s, areas, curvature=np.full(len(areas), kappa))
    a = fem.tract_system(g, 15, theta=theta).arrays
    rng = np.random.default_rng(0)
    xi, mu = 1e-4 * rng.standard_normal(16), rng.standard_normal(16)
    xn, mn = CN.step(xi, mu, 0.0, vo, dt, a)
    supplied, dissipated = fem.step_work(mu, mn, 0.0, vo, dt, a)
    e0, e1 = fem.energy(xi, mu, a), fem.energy(xn, mn, a)
    assert abs(e1 - e0 - supplied + dissipated) <= 1e-10 * max(e0, e1, abs(supplied))
