"""Resonances against closed forms (quarter-wave tube, resistive uniform tube, cone),
convergence order 2, the curvature factor Σ, and the time-domain tract's spectrum."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from casvoice.tract import fem
from casvoice.tract.geometry import TractGeometry, expansion, oe, uniform
from casvoice.tract.resonances import quarter_wave, refine_pole, resonances

C = 343.0


def test_uniform_tube_quarter_wave_within_0p1_percent():
    f = resonances(uniform(0.17, 3e-4), 100, count=4).frequencies_hz
    err = np.abs(f / quarter_wave(0.17, 4) - 1)
    assert np.all(err < 1e-3), err


def test_uniform_tube_pressure_modes_are_cosines():
    r = resonances(uniform(0.17, 3e-4), 100, count=3)
    for n in range(3):
        exact = np.cos((2 * n + 1) * np.pi * r.s / (2 * 0.17))
        assert np.max(np.abs(r.modes[:, n] - exact)) < 5e-3


def _orders(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


def test_eigenvalue_convergence_order_two_uniform():
    ns = (20, 40, 80, 160)
    errs = [
        np.abs(
            resonances(uniform(0.17, 3e-4), n, count=3).frequencies_hz / quarter_wave(0.17, 3) - 1
        )
        for n in ns
    ]
    orders = _orders(errs)  # per formant
    assert np.all(np.abs(orders - 2) < 0.05), orders


def _cone_frequencies(L, x0, count):
    """A = A0 (1 + s/x0)², p = sin(k(s + x0) + φ)/(s + x0): with p'(0) = 0 and p(L) = 0,
    tan(kL) = −k x0."""
    ks = []
    for n in range(1, count + 1):
        lo, hi = (n - 0.5) * np.pi / L + 1e-9, n * np.pi / L - 1e-9
        ks.append(brentq(lambda k: np.tan(k * L) + k * x0, lo, hi, xtol=1e-14))
    return np.array(ks) * C / (2 * np.pi)


def test_eigenvalue_convergence_order_two_cone():
    """A conical horn (radius linear in s), nodal areas exact: O(h²) to the Bessel-free
    closed form."""
    L, x0, A0 = 0.17, 0.05, 1e-4
    exact = _cone_frequencies(L, x0, 3)
    errs = []
    for n in (20, 40, 80, 160):
        s = np.linspace(0, L, n + 1)
        g = TractGeometry(s, A0 * (1 + s / x0) ** 2)
        errs.append(np.abs(resonances(g, n, count=3).frequencies_hz / exact - 1))
    orders = _orders(errs)
    assert np.all(np.abs(orders - 2) < 0.1), orders
    assert np.all(errs[-1] < 1e-3)


def test_constant_curvature_scales_formants_by_sigma():
    """Constant η: α = AΣ⁻² is AΣ⁻² everywhere, so ω_curved = Σ ω_straight exactly."""
    L, A, kappa = 0.17, 3e-4, 25.0
    g = uniform(L, A, curvature=kappa)
    sigma = (1 + (np.sqrt(A / np.pi) * kappa) ** 2 / 4) ** -0.5
    curved = resonances(g, 100, count=4).frequencies_hz
    straight = resonances(g, 100, count=4, curved=False).frequencies_hz
    assert np.allclose(curved / straight, sigma, rtol=1e-10, atol=0)  # eigh rounding
    assert np.all(np.abs(curved / (sigma * quarter_wave(L, 4)) - 1) < 1e-3)
    res_c = resonances(g, 100, count=4, mouth="resistive")
    res_s = resonances(g, 100, count=4, mouth="resistive", curved=False)
    assert np.all(res_c.frequencies_hz < res_s.frequencies_hz)


def test_curvature_lowers_every_formant_of_oe():
    """Min–max: a larger mass matrix (α = AΣ⁻² ≥ A) can only lower each eigenvalue."""
    g = oe()
    curved = resonances(g, 100, count=6).frequencies_hz
    straight = resonances(g, 100, count=6, curved=False).frequencies_hz
    assert np.all(curved <= straight)


@pytest.mark.parametrize("theta", [0.06, 0.3])
def test_resistive_uniform_tube_matches_closed_form(theta):
    """ψ = cosh(sx/c): tanh(sL/c) = −1/θ ⇒ F_n = (2n−1)c/4L, B = (c/2πL) ln((1+θ)/(1−θ))."""
    L = 0.17
    r = resonances(uniform(L, 3e-4), 200, count=4, mouth="resistive", theta=theta)
    bw = C / (2 * np.pi * L) * np.log((1 + theta) / (1 - theta))
    assert np.all(np.abs(r.frequencies_hz / quarter_wave(L, 4) - 1) < 2e-4)
    assert np.all(np.abs(r.bandwidths_hz / bw - 1) < 2e-3)
    assert np.all(np.abs(r.poles.real + np.pi * bw) < 2e-3 * np.pi * bw)


def test_resistive_bandwidth_converges_order_two():
    """The second bandwidth of the uniform resistive tube converges at order 2 (N = 20, 40, 80).

    Why this holds on any platform (x86_64, aarch64, any LAPACK): the relative errors measured,
    4.6e-3, 1.15e-3, 2.9e-4, are the discretisation's, and rounding is ≥ 10⁹ times smaller.
    :func:`~casvoice.tract.resonances.resistive` solves a balanced pencil and refines every pole
    on the tridiagonal problem (Rayleigh functional, μᵀKμ from differences), which agrees with
    a 40-digit solve of the same matrices to ~1e-16; the assembled matrices' own rounding moves
    B by ~1e-14 (relative) at these N. (The old unbalanced pencil left a LAPACK-dependent error
    of up to ~1e-5, which at N = 100 was an eighth of the discretisation error on aarch64 and bent
    the measured order to 1.80.) The margin is checked where the test runs: M, K and R are
    proportional to A, so a tube of a third (and a seventh) of the area has exactly the same
    poles while every rounding differs; that spread must stay below 1e-6 of the error.
    """
    L, theta = 0.17, 0.06
    bw = C / (2 * np.pi * L) * np.log((1 + theta) / (1 - theta))
    errs, floors = [], []
    for n in (20, 40, 80):
        b = [
            resonances(uniform(L, a), n, count=2, mouth="resistive", theta=theta).bandwidths_hz[1]
            for a in (3e-4, 1e-4, 3e-4 / 7)
        ]
        errs.append(abs(b[0] / bw - 1))
        floors.append(max(abs(x - b[0]) for x in b[1:]) / bw)
    assert np.all(np.array(floors) < 1e-6 * np.array(errs)), (errs, floors)
    assert np.all(np.abs(_orders(errs) - 2) < 0.05), _orders(errs)


def test_resistive_poles_are_refined_to_rounding():
    """The refined poles satisfy the quadratic problem to rounding: refining them once more
    (from the returned modes) moves them by at most a few ulps."""
    system = fem.tract_system(oe(), 100)
    r = resonances(oe(), 100, count=4, mouth="resistive")
    for pole, mode in zip(r.poles, r.modes.T, strict=True):
        again, _ = refine_pole(system.arrays, pole, mode)
        assert abs(again - pole) <= 1e-13 * abs(pole)
        assert abs(again.real - pole.real) <= 1e-11 * abs(pole.real)


def test_impulse_response_peaks_at_resistive_resonances():
    """CN-driven tract, impulse in v_o: the mouth-pressure spectrum peaks within one bin of
    each resistive resonance (Δt small enough that CN's frequency warping (2/Δt)
    arctan(ωΔt/2) stays below half a bin)."""
    g = oe()
    res = resonances(g, 100, count=4, mouth="resistive")
    system = fem.tract_system(g, 100)
    dt, T = 5e-6, 0.1
    steps = int(round(T / dt))
    vo = np.zeros(steps)
    vo[1] = 1.0
    p = fem.simulate(system, vo, dt, energy_every=steps).p_mouth
    spec = np.abs(np.fft.rfft(p))
    freqs = np.fft.rfftfreq(steps, dt)
    bin_hz = freqs[1]
    warp = np.abs(
        2 / dt * np.arctan(2 * np.pi * res.frequencies_hz * dt / 2) / (2 * np.pi)
        - res.frequencies_hz
    )
    assert np.all(warp < bin_hz / 2)
    for f, b in zip(res.frequencies_hz, res.bandwidths_hz, strict=True):
        window = (freqs > f - max(b, 3 * bin_hz)) & (freqs < f + max(b, 3 * bin_hz))
        peak = freqs[window][np.argmax(spec[window])]
        # A local maximum of the whole spectrum, within one bin of the resonance.
        k = int(round(peak / bin_hz))
        assert spec[k] >= spec[k - 1] and spec[k] >= spec[k + 1]
        assert abs(peak - f) <= bin_hz, (peak, f)


def test_expansion_tube_f1_close_to_thesis_values():
    """Spec §6: the chosen inlet puts F1(length) within 1.5 % of the thesis' tubes."""
    for length, f1_thesis in ((0.20, 438.8), (0.71, 123.2), (0.16, 560.0), (0.50, 175.0)):
        f1 = resonances(expansion(length), 100, count=1).frequencies_hz[0]
        assert abs(f1 / f1_thesis - 1) < 0.015, (length, f1)
        assert f1 > C / (4 * length)  # a narrow inlet at the closed end raises F1


def test_bad_mouth_name():
    from casvoice.errors import ParameterError

    with pytest.raises(ParameterError, match="mouth"):
        resonances(uniform(), mouth="open")


def test_first_resistive_resonance_from_the_dirichlet_mode():
    """Refining the Dirichlet mode onto the resistive-mouth pole gives the first pole of the
    whole pencil, to rounding, on tubes from narrow to wide and on oe."""
    from casvoice.tract import expansion, load, tract_system
    from casvoice.tract.resonances import first_resistive, resistive

    for g in (expansion(0.2), expansion(0.71), expansion(0.16, mouth_area=3e-4), load("oe")):
        system = tract_system(g, 100)
        full = resistive(system, 1)
        f1, b1 = first_resistive(system)
        assert f1 == pytest.approx(full.frequencies_hz[0], rel=1e-12)
        assert b1 == pytest.approx(full.bandwidths_hz[0], rel=1e-10)
