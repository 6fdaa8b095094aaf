"""The coupled map's split switching step (casvoice.engines.switch_step): the multipliers of
an orbit depend 7x less on where its Poincaré section lies, and the map does not jump where
the closing switch crosses a grid point. The truth is the flow's: the maps of two sections
are conjugate (equal multipliers, one period), and a flow's map is continuous."""

import numpy as np
import pytest

from casvoice.continuation.coupled_orbits import CoupledSection, coupled_orbit
from casvoice.errors import ParameterError
from casvoice.experiments.straight_tube import tube_model

DT = 1e-5


@pytest.fixture(scope="module")
def set2():
    """Set 2 at 0.24 m (it closes: v_o falls from ~15 m/s to 0 at each closing) and its orbit
    with the engine's switching step, whose section range gives the levels."""
    model = tube_model(0.24, "set2")
    return model, coupled_orbit(model, dt=DT, switching="ramp")


def _on_three_sections(model, orbit, switching):
    low, high = orbit.min_dW1, 2 * orbit.level - orbit.min_dW1
    orbits = [coupled_orbit(model, dt=DT, level=low + f * (high - low), switching=switching)
              for f in (0.4, 0.6, 0.8)]
    assert all(o.residual < 1e-11 and o.closes for o in orbits)
    return (np.array([o.period for o in orbits]),
            np.array([abs(o.multipliers[0]) for o in orbits]))


def test_multipliers_and_period_depend_less_on_the_section(set2):
    model, orbit = set2
    periods, lam = _on_three_sections(model, orbit, "split")
    # measured: |λ1| within 3.9e-4, the period within 2.3e-8 s (of 2.769 ms)
    assert np.ptp(lam) < 1e-3
    assert np.ptp(periods) < 1e-7
    # the engine's step (the tract over the whole step, v_o a ramp across the reset) moves
    # them with the section: measured 2.8e-3 and 3.0e-7 s
    periods_r, lam_r = _on_three_sections(model, orbit, "ramp")
    assert np.ptp(lam_r) > 1.5e-3 and np.ptp(periods_r) > 1.5e-7
    # both are discretisations of one orbit: the periods agree to a small part of a step
    assert abs(periods.mean() - periods_r.mean()) < 0.05 * DT


def test_the_map_does_not_jump_where_the_closing_crosses_the_grid(set2):
    """One state mapped on tubes 1 µm apart across the length where the closing switch
    crosses a grid point (near 0.24419 m for this state): the engine's step makes the period
    jump there (measured 3.3e-7 s); the split step does not, only its slope changes (by
    13 %: a second difference of ~1e-9 s at this spacing)."""
    _, orbit = set2
    lengths = np.arange(0.24400, 0.24440, 1e-6)
    periods = {"ramp": [], "split": []}
    for ell in lengths:
        model = tube_model(ell, "set2")
        for switching, out in periods.items():
            sec = CoupledSection(model, orbit.level, DT, rearm=orbit.section.rearm,
                                 switching=switching)
            out.append(sec.map(orbit.s0, jacobian=False).period)
    jumps = {k: np.abs(np.diff(v, 2)) for k, v in periods.items()}
    k = int(np.argmax(jumps["ramp"]))
    assert jumps["ramp"][k] > 1e-7 > 100 * np.median(jumps["ramp"])
    assert np.max(jumps["split"]) < jumps["ramp"][k] / 50


def test_an_unknown_switching_is_refused():
    with pytest.raises(ParameterError, match="switching"):
        CoupledSection(tube_model(0.24, "set2"), 2e-4, switching="jump")
