"""Glottal pulse models (spec §7): the LF model's defining conditions against quadrature,
the Fant pulse's shape and its fit to a simulated pulse."""

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import cumulative_trapezoid, quad

from casvoice.analysis.pulses import FantPulse, LFPulse, fant_fit
from casvoice.engines import simulate
from casvoice.errors import ParameterError


@settings(max_examples=30, deadline=None)
@given(rp=st.floats(0.3, 0.55), rk=st.floats(0.15, 0.6), ra=st.floats(0.005, 0.05),
       T0=st.floats(2.5e-3, 1.2e-2))
def test_lf_pulse_meets_its_conditions(rp, rk, ra, T0):
    """Continuity at te (E(te) = −Ee), zero net flow (adaptive quadrature of E), the closed
    flow = the integral of E, and the flow peak at tp — over the usual range of the shape
    parameters Rk = (te − tp)/tp and Ra = ta/T0."""
    tp = rp * T0
    te = min(tp * (1 + rk), 0.95 * T0)
    lf = LFPulse(tp, te, ra * T0, T0, Ee=2.0)
    assert lf.derivative(lf.te) == pytest.approx(-2.0, rel=1e-12)
    assert lf.derivative(lf.te * (1 + 1e-13)) == pytest.approx(-2.0, rel=1e-6)
    def E(t):
        return float(lf.derivative(t))

    parts = [quad(E, a, b, limit=200, epsabs=0, epsrel=1e-10)[0]
             for a, b in ((0, lf.tp), (lf.tp, lf.te), (lf.te, T0))]
    assert abs(sum(parts)) < 1e-8 * (abs(parts[0]) + abs(parts[1]) + abs(parts[2]))
    t = np.linspace(0, T0, 100_001)
    U = cumulative_trapezoid(lf.derivative(t), t, initial=0)
    np.testing.assert_allclose(lf.flow(t[:-1]), U[:-1], rtol=0, atol=1e-6 * np.max(U))
    assert t[np.argmax(U)] == pytest.approx(tp, abs=2 * T0 / 100_000)


def test_lf_pulse_rejects_impossible_timing():
    with pytest.raises(ParameterError, match="tp < te"):
        LFPulse(0.005, 0.004, 0.0001, 0.01)
    with pytest.raises(ParameterError, match="ta"):
        LFPulse(0.004, 0.006, 0.005, 0.01)
    with pytest.raises(ParameterError, match="2 tp"):
        LFPulse(0.002, 0.0045, 0.0001, 0.01)


def test_fant_pulse_shape():
    p = FantPulse(0.001, 0.005, 0.006, 2.0)
    t = np.array([0.0, 0.001, 0.003, 0.005, 0.006, 0.007])
    np.testing.assert_allclose(p(t), [0, 0, 1.0, 2.0, 0, 0], atol=1e-12)
    h = 1e-7  # continuous and flat at the peak: the change is O(h²), far below slope × h
    slope = 2.0 / 0.004
    assert abs(p(0.005 - h) - 2.0) < 1e-3 * slope * h
    assert abs(p(0.005 + h) - 2.0) < 1e-3 * slope * h
    assert np.all(np.diff(p(np.linspace(0.005, 0.006, 200))) <= 1e-15)  # falls monotonically
    with pytest.raises(ParameterError, match="skew"):
        FantPulse(0.0, 0.001, 0.003, 1.0)


def test_fant_fit_recovers_a_fant_pulse():
    """A 'simulation' whose flow is a Fant pulse train is fitted back exactly."""
    true = FantPulse(0.002, 0.0065, 0.0072, 3e-4)
    t = np.arange(0, 0.03, 1e-6)
    flow = true(np.mod(t, 0.01))
    sim = SimpleNamespace(t=t, flow=flow, switch_times=np.array([0.002, 0.0072, 0.012,
                                                                  0.0172, 0.022, 0.0272]),
                          switch_to_open=np.array([True, False] * 3))
    pulse, d = fant_fit(sim, period=1, skip=0.0)
    assert pulse.T1 == pytest.approx(0.012) and pulse.T2 == pytest.approx(0.0172)
    assert pulse.T_max == pytest.approx(0.0165, abs=1e-6) and pulse.U0 == pytest.approx(3e-4)
    assert d["rms_rel"] < 1e-3


def test_fant_fit_of_the_reference_glottis():
    """Fig. 2.7: the Fant pulse follows the simulated one to a few per cent of its peak."""
    sim = simulate("glottis", duration=0.3)
    pulse, d = fant_fit(sim)
    assert 0.85 < (pulse.T_max - pulse.T1) / (pulse.T2 - pulse.T1) < 0.97  # the pulse skew
    assert d["rms_rel"] < 0.1
    with pytest.raises(ParameterError, match="out of range"):
        fant_fit(sim, period=10_000)
