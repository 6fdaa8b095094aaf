"""Periodic orbits of the glottis on a level section ΔW1 = L (rising), which exists whether
or not the glottis closes, and their pseudo-arclength continuation through the grazing in
p_sub (issue 9 §4–5): against finite differences, the opening section, and simulation."""

import numpy as np
import pytest

from casvoice.analysis.oscillation import analyse_oscillation
from casvoice.continuation import periodic_orbit
from casvoice.continuation.level_section import (
    continue_level_orbits,
    level_for,
    level_map,
    level_orbit,
    state_on_level,
)
from casvoice.engines import simulate
from casvoice.errors import CasvoiceError, ParameterError
from casvoice.parameters import GlottisParameters


@pytest.fixture(scope="module")
def branch():
    return continue_level_orbits("p_sub", 330.0, 260.0, ds=0.05, ds_max=0.2)


def _orbit_at(params):
    sim = simulate(params, duration=0.3, scheme="accurate")
    level = level_for(sim, 0.15)
    x = state_on_level(sim, level, 0.15)
    for _ in range(10):
        m = level_map(x, params, level)
        x = x - np.linalg.solve(m.jac_x - np.eye(9), m.x1 - x)
    return level_orbit(params, x, level), level


def test_the_jacobians_by_ad_equal_finite_differences():
    p = GlottisParameters(p_sub=320.0)
    orb, level = _orbit_at(p)
    m = level_map(orb.x0, p, level)
    assert m.switches == 2  # a closing and an opening inside the period: saltations included
    fd = np.zeros((9, 9))
    for j in range(9):
        h = 1e-7 * max(abs(orb.x0[j]), 1e-3)
        xp, xm = orb.x0.copy(), orb.x0.copy()
        xp[j] += h
        xm[j] -= h
        fd[:, j] = (level_map(xp, p, level).x1 - level_map(xm, p, level).x1) / (2 * h)
    assert np.max(np.abs(fd - m.jac_x)) < 1e-6 * np.max(np.abs(m.jac_x))
    k = GlottisParameters.names().index("p_sub")
    h = 1e-3
    fdp = (level_map(orb.x0, p.with_(p_sub=320.0 + h), level).x1
           - level_map(orb.x0, p.with_(p_sub=320.0 - h), level).x1) / (2 * h)
    assert np.max(np.abs(fdp - m.jac_p[:, k])) < 1e-6 * np.max(np.abs(m.jac_p[:, k]))


def test_the_orbit_is_the_one_of_the_opening_section():
    """Two sections, one orbit: the same period and the same multipliers (but the zero of
    the flow direction), up to the fixed grid's different phase on the orbit."""
    p = GlottisParameters(p_sub=720.0)
    lo, _ = _orbit_at(p)
    op = periodic_orbit(p)
    assert lo.period == pytest.approx(op.period, rel=1e-5)
    np.testing.assert_allclose(np.abs(lo.multipliers[:3]), np.abs(op.multipliers[:3]), rtol=5e-3)
    assert lo.stable and lo.closes


def test_the_branch_crosses_the_grazing_where_simulation_stops_closing(branch):
    """The grazing (min ΔW1 = ε) is located on the branch; simulations 5 Pa either side of
    it close and do not close the glottis; the branch goes on below, where no opening
    section exists any more, with the simulated F0."""
    br, level = branch
    assert br.stopped == "range" and level > 2.5e-5
    (g,) = br.events_of("grazing")
    assert 280 < g.mu < 290 and g.converged
    for ps, closes in ((g.mu + 5, True), (g.mu - 5, False)):
        sim = simulate(GlottisParameters(p_sub=ps), duration=0.8, scheme="accurate")
        assert analyse_oscillation(sim, skip=0.5).closes == closes
    below = [pt for pt in br.points if pt.mu < g.mu - 5]
    assert below and all(pt.stable for pt in br.points)
    pt = below[-1]
    sim = simulate(GlottisParameters(p_sub=pt.mu), duration=0.8, scheme="accurate")
    f0 = 1 / level_map(pt.x, GlottisParameters(p_sub=pt.mu), level).period
    assert f0 == pytest.approx(analyse_oscillation(sim, skip=0.5).f0_hz, rel=1e-4)


def test_the_grazing_does_not_depend_on_the_section(branch):
    br, _ = branch
    (g,) = br.events_of("grazing")
    other, _ = continue_level_orbits("p_sub", 300.0, 270.0, level=2e-4, ds=0.05)
    (h,) = other.events_of("grazing")
    assert h.mu == pytest.approx(g.mu, abs=1e-3)


def test_level_section_errors():
    p = GlottisParameters()
    with pytest.raises(ParameterError, match="above eps"):
        level_map(np.zeros(9), p, 1e-5)
    with pytest.raises(CasvoiceError, match="no oscillation"):
        level_map(np.zeros(9), p, 5e-3, max_period=0.01)  # ΔW1 never gets that wide
    with pytest.raises(ParameterError, match="unknown parameter"):
        continue_level_orbits("psub", 300.0, 280.0)
