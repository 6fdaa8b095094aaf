"""Periodic orbits and Floquet multipliers of the glottis: the orbit against the simulated
oscillation, the AD monodromy against finite differences, the dominant multiplier against
the decay of a perturbation in an independent, finer simulation."""

import numpy as np
import pytest

from casvoice.continuation import periodic_orbit, poincare_map
from casvoice.engines import simulate
from casvoice.errors import CasvoiceError


@pytest.fixture(scope="module")
def orbit():
    return periodic_orbit()


def test_orbit_is_the_simulated_oscillation(orbit):
    assert orbit.residual < 1e-12 and orbit.iterations <= 6
    sim = simulate("glottis", duration=0.5, scheme="accurate")
    opens = sim.switch_times[sim.switch_to_open]
    assert orbit.period == pytest.approx(np.mean(np.diff(opens[-10:])), rel=1e-5)
    assert orbit.stable
    # the flow direction: P maps a shift along the orbit back to the same opening state
    assert np.min(np.abs(orbit.multipliers)) < 1e-8


def test_monodromy_by_ad_equals_finite_differences(orbit):
    """The Jacobian through the located switches (saltation included) against central
    differences of the Poincaré map itself."""
    x0, M = orbit.x0, orbit.monodromy
    fd = np.zeros_like(M)
    for j in range(9):
        h = 1e-7 * max(abs(x0[j]), 1e-3)
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        fd[:, j] = (poincare_map(xp, orbit.params)[0] - poincare_map(xm, orbit.params)[0]) / (2 * h)
    assert np.max(np.abs(fd - M)) < 1e-6 * np.max(np.abs(M))


@pytest.mark.parametrize("compiled", [True, False])
def test_dominant_multiplier_is_the_decay_of_a_perturbation(orbit, compiled):
    """Start on the orbit, displaced along the dominant Floquet direction, and simulate with
    a 10× finer step: the deviation of successive periods shrinks by |λ_1| per period.

    The start lies on the opening section, ΔW1 = ε up to rounding, so the sign of the
    computed ΔW1 − ε is rounding's choice: it differs between compiled and interpreted
    functions and between CPUs (−4.4e-20 compiled, +1.0e-20 interpreted on aarch64). The
    run therefore says that it starts open, as the Poincaré map does; a start taken from the
    sign would register a spurious opening at t ≈ 1e-19 s and a wrong first period. It is
    run both compiled and interpreted, the two roundings at hand on one machine."""
    w, V = np.linalg.eig(orbit.monodromy)
    k = int(np.argmax(np.abs(w)))
    assert abs(w[k].imag) < 1e-12  # real, so the decay is monotone
    v = np.real(V[:, k]) / np.linalg.norm(np.real(V[:, k]))
    x = orbit.x0 + 1e-3 * np.linalg.norm(orbit.x0) * v
    sim = simulate(orbit.params, duration=0.15, scheme="accurate", dt=2e-6, x0=x,
                   initial_mode="open", compile=compiled)
    per = np.diff(sim.switch_times[sim.switch_to_open])
    dev = per[:-1] - per[-1]
    ratios = dev[1:6] / dev[:5]
    np.testing.assert_allclose(ratios, abs(w[k]), rtol=0.01)


def test_no_oscillation_is_reported():
    from casvoice.parameters import GlottisParameters

    with pytest.raises(CasvoiceError, match="oscillate"):
        periodic_orbit(GlottisParameters(p_sub=50.0), settle=0.1)


def test_orbit_command(capsys):
    import json

    from casvoice.cli import main

    assert main(["orbit", "--preset", "glottis-asym", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 110 < out["f0_hz"] < 118 and out["stable"] and len(out["multipliers"]) == 9
    assert out["multipliers"][0]["abs"] >= out["multipliers"][-1]["abs"]
    assert main(["orbit", "--set", "p_sub=50"]) == 2
    assert "does not oscillate" in capsys.readouterr().err


def test_continuation_in_p_sub_follows_the_orbit_and_stops_at_grazing():
    from casvoice.continuation import continue_orbit
    from casvoice.parameters import GlottisParameters

    with pytest.warns(DeprecationWarning, match="continue_level_orbits"):
        b = continue_orbit("p_sub", [800.0, 760.0, 720.0])
    assert b.stopped == "range" and list(b.mu) == [800.0, 760.0, 720.0]
    assert np.all(np.diff(b.f0_hz) < 0) and np.all(b.max_multiplier < 1)  # F0 falls with p_sub
    direct = periodic_orbit(GlottisParameters(p_sub=720.0))
    np.testing.assert_allclose(b.orbits[-1].x0, direct.x0, rtol=0, atol=1e-10 * np.max(np.abs(direct.x0)))
    # below ~290 Pa the folds still oscillate but no longer close: the branch ends there
    with pytest.warns(DeprecationWarning):
        low = continue_orbit("p_sub", [320.0, 300.0, 280.0])
    assert list(low.mu) == [320.0, 300.0] and low.stopped == "error"
    assert "280" in low.message and "closing" in low.message
    sim = simulate(GlottisParameters(p_sub=280.0), duration=0.6, scheme="accurate")
    assert not np.any(sim.switch_times > 0.4) and sim.dW1[sim.t > 0.4].min() > sim.params.eps
