"""The glottis fit's pieces (casvoice.inverse.{fit_parameters, least_squares, glottis_fit})
against independent truths: finite differences of every derivative the fit uses, a least-
squares problem with a known answer, and a round trip on the model's own pulse."""

import math

import numpy as np
import pytest

from casvoice.analysis.gci import glottal_instants
from casvoice.analysis.pulse_target import pulse_target
from casvoice.continuation.orbit_sensitivity import orbit_sensitivity
from casvoice.continuation.orbits import periodic_orbit
from casvoice.engines import simulate
from casvoice.errors import NoRealSolutionError, ParameterError
from casvoice.glottis import natural_frequencies
from casvoice.inverse import fit_parameters as FP
from casvoice.inverse.glottis_fit import (
    FitWeights,
    affine_residual,
    fit_glottis,
    harmonic_levels,
    model_pulse,
)
from casvoice.inverse.least_squares import ipopt_least_squares
from casvoice.parameters import GlottisParameters


def test_affine_residual_derivative_is_the_variable_projection_one():
    rng = np.random.default_rng(1)
    y = rng.random(40)
    u0, D = rng.random(40), rng.standard_normal((40, 3))

    def e_of(c):
        return affine_residual(u0 + D @ c, y, np.zeros((40, 0)))[0]

    e, De, a, c = affine_residual(u0, y, D)
    # the fitted map is the least-squares one: its residual is orthogonal to u and 1
    assert abs(e @ u0) < 1e-12 and abs(e.sum()) < 1e-12
    h = 1e-6
    fd = np.column_stack([(e_of(h * np.eye(3)[j]) - e_of(-h * np.eye(3)[j])) / (2 * h)
                          for j in range(3)])
    np.testing.assert_allclose(De, fd, atol=1e-8)


@pytest.mark.parametrize("values", [
    {"k_scale": 1.3, "b": 0.07, "C_g": 9e-11, "g": 3e-4, "C_iner": 4000.0, "p_sub": 900.0},
    {"f1": 110.0, "f2": 130.0},
])
def test_free_parameter_maps_match_finite_differences(values):
    base = GlottisParameters()
    params, D = FP.apply(base, values)
    for name, v in values.items():
        h = 1e-6 * v
        pp, _ = FP.apply(base, {**values, name: v + h})
        pm, _ = FP.apply(base, {**values, name: v - h})
        for field in D:
            fd = (getattr(pp, field) - getattr(pm, field)) / (2 * h)
            assert D[field].get(name, 0.0) == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_the_eigenfrequency_map_is_the_stiffness_inversion():
    params, _ = FP.apply(GlottisParameters(), {"f1": 110.0, "f2": 130.0})
    for fold in (1, 2):
        np.testing.assert_allclose(natural_frequencies(params, fold), [110.0, 130.0], rtol=1e-9)
    assert FP.ratio_bound(params) > 1  # the inversion's real range has a floor in f2/f1
    with pytest.raises(NoRealSolutionError):
        FP.apply(GlottisParameters(), {"f1": 110.0, "f2": 110.5})


def test_free_names_and_bounds_are_checked():
    with pytest.raises(ParameterError, match="distinct names"):
        FP.check_free(["stiffness"])
    with pytest.raises(ParameterError, match="together"):
        FP.check_free(["f1"])
    with pytest.raises(ParameterError, match="either k_scale or f1"):
        FP.check_free(["k_scale", "f1", "f2"])
    with pytest.raises(ParameterError, match="outside the fit's bounds"):
        FP.log_bounds(("p_sub",), {"p_sub": 5000.0})


def test_gauss_newton_ipopt_solves_a_bounded_rosenbrock():
    def fun(x):
        r = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
        return r, np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])

    res = ipopt_least_squares(fun, [-1.2, 1.0], [-5, -5], [5, 5], tol=1e-12)
    np.testing.assert_allclose(res.x, [1, 1], atol=1e-8)
    # with x0 ≤ 0.5 active the optimum moves onto the bound: x = (0.5, 0.25)
    res = ipopt_least_squares(fun, [-1.2, 1.0], [-5, -5], [0.5, 5], tol=1e-12)
    np.testing.assert_allclose(res.x, [0.5, 0.25], atol=1e-6)
    # a linear constraint x1 − x0 ≥ 0.5 (A x ≥ lbg)
    res = ipopt_least_squares(fun, [0.0, 1.0], [-5, -5], [5, 5], A=[[-1.0, 1.0]], lbg=[0.5],
                              ubg=[np.inf], tol=1e-12)
    assert res.x[1] - res.x[0] >= 0.5 - 1e-8
    assert res.success


@pytest.fixture(scope="module")
def reference_target():
    """The reference glottis' own flow, sampled at 10 kHz, through the recording's target."""
    p = GlottisParameters()
    sim = simulate(p, duration=0.5, scheme="accurate", progress=False)
    fs = 10000.0
    grid = np.arange(0.25, sim.t[-1], 1 / fs)
    flow = np.interp(grid, sim.t, sim.flow)
    return p, pulse_target(flow, fs, glottal_instants(flow, fs), cycles=8), fs


def test_model_pulse_derivatives_match_finite_differences(reference_target):
    p, tg, _ = reference_target
    orb0 = periodic_orbit(p)
    s = orbit_sensitivity(p, orb0.x0, ("k11", "g"))
    u, du_dp, du_ds = model_pulse(s, tg.phase, 0.3)
    h = 1e-6
    up, _, _ = model_pulse(s, tg.phase, 0.3 + h)
    um, _, _ = model_pulse(s, tg.phase, 0.3 - h)
    fwd, bwd = (up - u) / h, (u - um) / h
    ok = np.abs(fwd - bwd) <= 1e-6 * np.abs(fwd).max()  # not on a kink of the interpolation
    assert ok.mean() > 0.9
    np.testing.assert_allclose(du_ds[ok], fwd[ok], rtol=1e-4, atol=1e-6 * np.abs(fwd).max())
    for i, name in enumerate(("k11", "g")):
        v = getattr(p, name)
        hp = 1e-5 * v
        sp = orbit_sensitivity(p.with_(**{name: v + hp}), s.x0, ())
        sm = orbit_sensitivity(p.with_(**{name: v - hp}), s.x0, ())
        fd = (model_pulse(sp, tg.phase, 0.3)[0] - model_pulse(sm, tg.phase, 0.3)[0]) / (2 * hp)
        np.testing.assert_allclose(du_dp[:, i], fd, rtol=2e-3, atol=2e-3 * np.ptp(u) / v)


def test_round_trip_on_the_models_own_pulse(reference_target):
    """Start 20 % stiffer, with another gap and inertance; the fit must come back to the
    reference glottis that made the pulse: F0 to 0.1 %, the springs to the interval it
    reports, and a shape misfit at the target's sampling floor."""
    p, tg, fs = reference_target
    start = p.with_(**{k: 1.2 * getattr(p, k) for k in FP.SPRINGS}, g=0.3e-3, C_iner=5000.0)
    fit = fit_glottis(tg, start, ("k_scale", "g", "C_iner"), weights=FitWeights(shape=0.02),
                      fs=fs)
    assert fit.success
    assert fit.f0_hz == pytest.approx(tg.f0_hz, rel=1e-3)
    assert abs(fit.oq - tg.oq) < 0.01
    assert fit.shape_rms < 0.01 < fit.shape_rms_start
    truth = {"k_scale": 1 / 1.2, "g": p.g, "C_iner": p.C_iner}
    for k, v in truth.items():
        lo, hi = fit.identifiability.interval[k]
        assert lo < v < hi, (k, lo, v, hi)
    assert fit.free["k_scale"] == pytest.approx(truth["k_scale"], rel=0.03)
    # the parameters for `simulate --set` are the springs, the gap and the inertance
    assert set(fit.parameters) == {*FP.SPRINGS, "g", "C_iner"}
    assert fit.parameters["k11"] == pytest.approx(fit.free["k_scale"] * start.k11)
    assert math.isfinite(fit.seconds)


def test_harmonic_levels_and_their_derivative():
    """The levels of a two-harmonic period are its amplitude ratio in dB; their derivative
    against central differences along random directions."""
    m = 100
    ph = np.arange(m) / m
    u = 3.0 * np.cos(2 * np.pi * ph + 0.3) + 0.5 * np.sin(4 * np.pi * ph) + 0.1
    L, _ = harmonic_levels(u, np.zeros((m, 0)), 3)
    assert L[0] == 0 and L[1] == pytest.approx(20 * math.log10(0.5 / 3.0), abs=1e-10)
    rng = np.random.default_rng(0)
    u = u + 0.05 * rng.standard_normal(m)
    Du = rng.standard_normal((m, 2))
    L, dL = harmonic_levels(u, Du, 10)
    h = 1e-6
    for j in range(2):
        fd = (harmonic_levels(u + h * Du[:, j], Du[:, :0], 10)[0]
              - harmonic_levels(u - h * Du[:, j], Du[:, :0], 10)[0]) / (2 * h)
        np.testing.assert_allclose(dL[:, j], fd, rtol=1e-5, atol=1e-6)


def test_the_targets_envelope_is_the_lf_pulses():
    """The target's harmonic levels on an LF train (16 kHz, 1 % jitter) against the LF
    period's Fourier series by quadrature (tests/test_voice_quality.py): harmonics 2–10
    within 0.1 dB (measured ≤ 0.03)."""
    from test_gci import SHAPE, lf_train

    from casvoice.analysis.pulses import LFPulse

    U, _, _ = lf_train(100.0, 16000.0)
    tg = pulse_target(U, 16000.0, glottal_instants(U, 16000.0))
    n = 1 << 18
    A = np.abs(np.fft.rfft(LFPulse(*SHAPE, 1.0).flow(np.arange(n) / n)))[1:11]
    np.testing.assert_allclose(tg.harmonics_db[:10], 20 * np.log10(A / A[0]), atol=0.1)


def test_the_envelope_pins_what_the_shape_leaves_loose(reference_target):
    """On the model's own pulse, the envelope (all its 29 harmonics up to 0.45 fs, 1 dB)
    brings the springs' scale back within 0.5 % and g and C_iner within 5 % (measured
    0.02 %, 1.7 %, 1.9 %; the shape alone: 2 %, 11 %, 15 %)."""
    p, tg, fs = reference_target
    start = p.with_(**{k: 1.2 * getattr(p, k) for k in FP.SPRINGS}, g=0.3e-3, C_iner=5000.0)
    w = FitWeights(shape=0.02, spectrum=1.0, spectrum_max_hz=0.45 * fs)
    fit = fit_glottis(tg, start, ("k_scale", "g", "C_iner"), weights=w, fs=fs)
    assert fit.success and fit.spectrum["fitted"]
    assert fit.free["k_scale"] == pytest.approx(1 / 1.2, rel=0.005)
    assert fit.free["g"] == pytest.approx(p.g, rel=0.05)
    assert fit.free["C_iner"] == pytest.approx(p.C_iner, rel=0.05)
    assert fit.spectrum["rms_db"] < fit.spectrum["rms_db_start"]
    assert "spectrum" in fit.identifiability.noise_scale
