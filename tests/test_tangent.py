"""The compiled tangent run (casvoice.engines.tangent) and the coupled Lyapunov exponent it
gives (casvoice.continuation.lyapunov.tangent_lyapunov)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from casvoice.continuation import coupled_orbit
from casvoice.continuation.lyapunov import (
    _Coordinates,
    _FlowDirection,
    tangent_lyapunov,
    tangent_scales,
    tangent_window,
)
from casvoice.engines import simulate
from casvoice.engines.coupled import bind, coupled_z_from, state_layout, step_function
from casvoice.engines.scheme import get_scheme
from casvoice.engines.tangent import TANGENT_STEPS, tangent_chunk_function
from casvoice.errors import ParameterError
from casvoice.experiments.regime_map import MapModel
from casvoice.tract.fem import tract_system

DT = 2e-5
SCH = get_scheme("accurate")


@pytest.fixture(scope="module")
def closing():
    """set 2 on a 0.30 m tube at 1800 Pa (feedback): a closing orbit, settled."""
    m = MapModel(case="set2").build({"p_sub": 1800.0, "length": 0.30})
    sim = simulate(m, duration=0.3, dt=DT, scheme="accurate")
    system = m.system()
    n = system.n_elements + 1
    run = bind(m, DT, SCH.tract_method, system)
    z = coupled_z_from(sim.final_state, SCH, system, DT, m.parameters.rho)
    return m, sim, run, z, n


def _nominal(z, steps, run, n):
    step = step_function("accurate", n)
    for _ in range(steps):
        z = np.asarray(step(z, run.p, run.q)[0]).ravel()
    return z


def test_tangent_equals_central_differences_through_the_switches(closing):
    """One call (500 steps, 3 periods: the contact is entered and left) against central
    differences of the nominal steps, in a direction scaled to the state's sizes."""
    m, sim, run, z, n = closing
    v = np.random.default_rng(0).standard_normal(z.size) * (np.abs(z) + 1e-9)
    ZL = state_layout(SCH, n)
    v[[ZL["t"], ZL["mode"], ZL["t_prev"]]] = 0.0
    F, _ = tangent_chunk_function(n, 1)
    w = np.asarray(F(np.concatenate([z, v]), run.p, run.q)[0]).ravel()
    z_end, v_end = w[: z.size], w[z.size:]
    ref = _nominal(z, TANGENT_STEPS, run, n)
    assert np.max(np.abs(z_end - ref)) <= 1e-12 * np.max(np.abs(ref))
    # the window holds switches of the contact (so the test covers the located ones)
    later = simulate(m, duration=TANGENT_STEPS * DT, dt=DT, scheme="accurate",
                     state=sim.final_state)
    assert len(later.switch_times) >= 1
    h = 1e-6
    fd = (_nominal(z + h * v, TANGENT_STEPS, run, n)
          - _nominal(z - h * v, TANGENT_STEPS, run, n)) / (2 * h)
    assert np.max(np.abs(fd - v_end)) <= 1e-6 * np.max(np.abs(v_end))


def test_gauge_and_time_shift_are_exact_symmetries_of_the_tangent(closing):
    """A uniform shift of ξ (σ shifted by c = 2ρ/Δt) and of the carried times map to
    themselves: the two directions the exponent divides out exactly."""
    m, _, run, z, n = closing
    ZL = state_layout(SCH, n)
    c = 2 * m.parameters.rho / DT
    F, _ = tangent_chunk_function(n, 1)
    gauge = np.zeros(z.size)
    gauge[ZL["xi"]], gauge[ZL["sigma"]] = 1.0, c
    shift = np.zeros(z.size)
    shift[[ZL["t"], ZL["t_prev"]]] = 1.0
    for v in (gauge, shift):
        out = np.asarray(F(np.concatenate([z, v]), run.p, run.q)[0]).ravel()[z.size:]
        assert np.max(np.abs(out - v)) <= 1e-9 * np.max(np.abs(v))


def test_flow_direction_is_the_rate_of_the_trajectory(closing):
    """f at the state against the trajectory's own rate: the glottis states by central
    differences of a run's outputs (O(Δt²), far smaller than the tolerance)."""
    m, sim, run, z, n = closing
    f = _FlowDirection(m, m.system(), DT, m.parameters.rho)(z)
    later = simulate(m, duration=4 * DT, dt=DT, scheme="accurate", state=sim.final_state)
    x = np.asarray(later.x, float)  # rows: steps from the state (row 0 is the state)
    rate = (x[1] - sim.x[-2]) / (2 * DT)
    ZL = state_layout(SCH, n)
    fx = f[ZL["x"]]
    assert np.allclose(fx, rate, rtol=2e-2, atol=2e-2 * np.max(np.abs(rate)))


def test_tangent_window_is_the_simulation_from_the_same_state(closing):
    """The map's window from the tangent run (its nominal half) against a plain simulation
    of the same span from the same state: the same steps, outputs, switches, snapshots,
    end state and acoustic work; and its λ is the one tangent_lyapunov gives."""
    m, sim, _, _, _ = closing
    span, align = 12 * TANGENT_STEPS * DT, 2 * TANGENT_STEPS * DT
    scales = tangent_scales(sim, since=0.5)
    lam, win = tangent_window(m, sim.final_state, span - align, scales=scales, align=align)
    ref = simulate(m, duration=span, dt=DT, scheme="accurate", state=sim.final_state)
    assert win.t.shape == ref.t.shape and win.steps == ref.steps
    assert np.max(np.abs(win.t - ref.t)) <= 1e-12
    for a, b in ((win.x, ref.x), (win.p_c, ref.p_c), (win.p_mouth, ref.p_mouth),
                 (win.v_mouth, ref.v_mouth)):
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))
    assert len(ref.switch_times) >= 4
    assert np.array_equal(win.switch_to_open, ref.switch_to_open)
    assert np.max(np.abs(win.switch_times - ref.switch_times)) <= 1e-12
    zw, zr = win.final_state.z, ref.final_state.z
    assert np.max(np.abs(zw - zr)) <= 1e-9 * np.max(np.abs(zr))
    assert win.end["work_supplied"] == pytest.approx(ref.end["work_supplied"], rel=1e-9)
    assert win.end["work_dissipated"] == pytest.approx(ref.end["work_dissipated"], rel=1e-9)
    # snapshots: every tangent chunk, at the plain run's snapshot times among them
    common = np.isin(np.round(ref.snapshots["t"] / DT), np.round(win.snapshots["t"] / DT))
    assert common.sum() >= 2
    k = np.isin(np.round(win.snapshots["t"] / DT), np.round(ref.snapshots["t"] / DT))
    assert np.allclose(win.snapshots["xi"][k], ref.snapshots["xi"][common], rtol=0,
                       atol=1e-9 * np.max(np.abs(ref.snapshots["xi"])))
    only = tangent_lyapunov(m, sim.final_state, span - align, scales=scales, align=align)
    assert lam == only


def test_the_modal_tangent_run_is_the_nodal_one(closing):
    """The tangent run with the tract in its eigenbasis (another algorithm for the same
    discrete map: 2 × 2 blocks instead of two LDLᵀ solves, in other coordinates) against the
    nodal run, checked above against central differences: the window's outputs and end
    state to rounding (measured 2e-12 of their range); λ to 1e-5 and its spread to 1e-4
    relative. The estimates carry more than rounding: each renormalisation takes out the
    flow direction, a difference quotient over δ = 10⁻³ Δt that magnifies the two forms'
    1e-12 difference in the state by ~1/(ωδ) ≈ 5e4. Measured: λ 2e-8, the spread 2e-8 here
    and 1.7e-6 in a fresh build on another machine (its own compiled code, its rounding)."""
    m, sim, _, _, _ = closing
    span, align = 12 * TANGENT_STEPS * DT, 2 * TANGENT_STEPS * DT
    scales = tangent_scales(sim, since=0.5)
    runs = {b: tangent_window(m, sim.final_state, span - align, scales=scales, align=align,
                              tract_basis=b) for b in ("nodal", "modal", "auto")}
    (ln, wn), (lm, wm) = runs["nodal"], runs["modal"]
    assert len(wn.switch_times) >= 4 and wn.steps == wm.steps
    for a, b in ((wm.x, wn.x), (wm.p_c, wn.p_c), (wm.p_mouth, wn.p_mouth)):
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b))
    zn, zm = wn.final_state.z, wm.final_state.z
    assert np.max(np.abs(zm - zn)) <= 1e-9 * np.max(np.abs(zn))
    assert lm.value == pytest.approx(ln.value, rel=1e-5)
    assert lm.spread == pytest.approx(ln.spread, rel=1e-4)
    assert lm.crossings == ln.crossings
    assert runs["auto"][0].value == lm.value  # this tract has a basis: auto is modal


def test_the_tangent_runs_tract_basis_is_checked(closing):
    """A tract without a usable basis (θ → ∞: defective) is refused by ``modal`` with the
    reason, and ``auto`` steps it nodally; an unknown value is refused by name."""
    m, sim, _, _, _ = closing
    stiff = tract_system(m.geometry, m.n_elements, theta=1e6)
    with pytest.raises(ParameterError, match="ill-conditioned"):
        _Coordinates("modal", stiff, DT, m.parameters.rho)
    assert not _Coordinates("auto", stiff, DT, m.parameters.rho).modal
    assert _Coordinates("auto", m.system(), DT, m.parameters.rho).modal
    with pytest.raises(ParameterError, match="tract_basis"):
        tangent_lyapunov(m, sim.final_state, 0.02, scales=tangent_scales(sim),
                         tract_basis="eigen")


@pytest.mark.slow
def test_coupled_lyapunov_converges_to_the_floquet_multiplier(closing):
    """λ by the tangent run against log|λ1|/T of the coupled orbit (Newton on the level
    section, the structured monodromy's eigenvalues: another code path, no tangent run).
    The tract gives multipliers of nearly one modulus (0.7885, 0.7881, ...) between which one
    vector beats: the estimate converges as 1/n (measured −74.0, −72.5, −71.8 1/s at 20, 40,
    80 periods against −69.4)."""
    m, sim, _, _, _ = closing
    orb = coupled_orbit(m)
    truth = math.log(abs(orb.multipliers[0])) / orb.period
    f0 = 1 / orb.period
    win = simulate(m, duration=0.1, dt=DT, scheme="accurate", state=sim.final_state)
    errs = []
    for periods in (20, 80):
        lam = tangent_lyapunov(m, sim.final_state, periods / f0, scales=tangent_scales(win),
                               align=5 / f0, period=1 / f0)
        assert lam.value < 0 and lam.crossings >= periods - 1
        errs.append(abs(lam.value - truth) / abs(truth))
    assert errs[0] < 0.10 and errs[1] < 0.05 and errs[1] < errs[0]
