"""The compiled tangent run (casvoice.engines.tangent) and the coupled Lyapunov exponent it
gives (casvoice.continuation.lyapunov.tangent_lyapunov)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from casvoice.continuation import coupled_orbit
from casvoice.continuation.lyapunov import _FlowDirection, tangent_lyapunov, tangent_scales
from casvoice.engines import simulate
from casvoice.engines.coupled import bind, coupled_z_from, state_layout, step_function
from casvoice.engines.scheme import get_scheme
from casvoice.engines.tangent import TANGENT_STEPS, tangent_chunk_function
from casvoice.experiments.regime_map import MapModel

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
    """One call (250 steps, 1.5 periods: the contact is entered and left) against central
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
