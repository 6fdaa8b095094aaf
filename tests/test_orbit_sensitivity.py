"""The periodic orbit's parameter sensitivities (casvoice.continuation.orbit_sensitivity)
against central finite differences of orbits recomputed from scratch: the period, the
closing instant and the flow at fixed instants, each with the orbit's own move included."""

import numpy as np
import pytest

from casvoice.continuation.orbit_sensitivity import orbit_sensitivity
from casvoice.continuation.orbits import periodic_orbit
from casvoice.errors import ParameterError
from casvoice.parameters import GlottisParameters

WRT = ("k11", "g", "C_iner", "L2", "p_sub", "A_o", "b21")


@pytest.fixture(scope="module")
def base():
    p = GlottisParameters()
    orb = periodic_orbit(p)
    return p, orb, orbit_sensitivity(p, orb.x0, WRT)


def test_the_orbit_is_the_periodic_orbit(base):
    p, orb, s = base
    assert s.period == pytest.approx(orb.period, rel=1e-10)
    assert s.residual < 1e-10
    # closed at the section's end: the flow starts and ends at rest
    assert s.flow[0] == 0 and s.flow[-1] == 0
    assert 0.4 < s.open_quotient < 0.8


@pytest.mark.parametrize("name", WRT)
def test_sensitivities_match_finite_differences(base, name):
    p, _, s = base
    i = WRT.index(name)
    v = getattr(p, name)
    h = 1e-4 * v
    sp = orbit_sensitivity(p.with_(**{name: v + h}), s.x0, ())
    sm = orbit_sensitivity(p.with_(**{name: v - h}), s.x0, ())
    fd_T = (sp.period - sm.period) / (2 * h)
    fd_c = (sp.t_close - sm.t_close) / (2 * h)
    assert s.d_period[i] == pytest.approx(fd_T, rel=1e-4, abs=1e-9 * s.period / v)
    assert s.d_close[i] == pytest.approx(fd_c, rel=1e-4, abs=1e-9 * s.period / v)
    # the flow at fixed instants inside the open phase (same step grid in both runs)
    k = np.arange(20, int(0.9 * s.t_close / s.dt), 37)
    fd_f = (sp.flow[k] - sm.flow[k]) / (2 * h)
    scale = np.max(np.abs(s.flow)) / v
    np.testing.assert_allclose(s.d_flow[k, i], fd_f, rtol=1e-4, atol=1e-6 * scale)


def test_unknown_parameter_is_refused(base):
    p, orb, _ = base
    with pytest.raises(ParameterError, match="unknown parameter"):
        orbit_sensitivity(p, orb.x0, ("stiffness",))
