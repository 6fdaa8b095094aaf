"""Measured convergence orders in Δt, on switching instants and on F0 (spec §4).

The thesis claims O(Δt³) for its scheme; its first-order semi-implicit Euler flow step makes
it O(Δt) (measured here). The accurate engine (ARS(4,4,3) IMEX, switches located inside the
step) is third order.
"""

import numpy as np
import pytest

from casvoice.analysis.metrics import pulse_metrics
from casvoice.engines import simulate

T = 0.03  # seven switches
DTS = np.array([2e-5, 1e-5, 5e-6, 2.5e-6])


@pytest.fixture(scope="module")
def reference():
    return simulate("glottis", duration=T, dt=1e-6, scheme="accurate")


def _order(errors):
    slope = np.polyfit(np.log(DTS[: len(errors)]), np.log(errors), 1)[0]
    return slope


def _switch_errors(scheme, reference):
    errs = []
    for dt in DTS:
        s = simulate("glottis", duration=T, dt=dt, scheme=scheme)
        assert len(s.switch_times) == len(reference.switch_times)
        errs.append(np.max(np.abs(s.switch_times - reference.switch_times)))
    return np.array(errs)


def test_reference_has_switches(reference):
    assert len(reference.switch_times) >= 6


def test_thesis_scheme_is_first_order_in_switch_times(reference):
    p = _order(_switch_errors("thesis", reference))
    assert 0.9 < p < 1.3, p


def test_accurate_scheme_is_third_order_in_switch_times(reference):
    errs = _switch_errors("accurate", reference)
    p = _order(errs)
    assert 2.7 < p < 3.5, p
    assert errs[1] < 1e-6  # at the reference step size, switches are located to < 1 µs


@pytest.mark.slow
def test_f0_convergence_orders():
    """F0 over 0.25 s: errors against a fine accurate run fall at the engines' orders."""
    dts = np.array([2e-5, 1e-5, 5e-6])
    ref = pulse_metrics(
        simulate("glottis", duration=0.25, dt=1e-6, scheme="accurate"), skip=0.1
    ).f0_hz
    for scheme, lo, hi in (("thesis", 0.8, 1.4), ("accurate", 2.5, 3.6)):
        e = [
            abs(
                pulse_metrics(
                    simulate("glottis", duration=0.25, dt=dt, scheme=scheme), skip=0.1
                ).f0_hz
                - ref
            )
            for dt in dts
        ]
        p = np.polyfit(np.log(dts), np.log(e), 1)[0]
        assert lo < p < hi, (scheme, p, e)
