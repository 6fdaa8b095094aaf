"""The glottis fit's pieces (casvoice.inverse.{fit_parameters, least_squares, orbit_pulse,
glottis_residual, identifiability, glottis_fit}) against independent truths: finite
differences of every derivative the fit uses, a least-squares problem with a known answer,
the residual's named rows against a construction by hand, and a round trip on the model's
own pulse."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from casvoice.analysis.gci import glottal_instants
from casvoice.analysis.pulse_target import PulseTarget, pulse_target
from casvoice.continuation.orbit_sensitivity import orbit_sensitivity
from casvoice.continuation.orbits import periodic_orbit
from casvoice.engines import simulate
from casvoice.errors import NoRealSolutionError, ParameterError
from casvoice.glottis import natural_frequencies
from casvoice.inverse import fit_parameters as FP
from casvoice.inverse.glottis_fit import FitWeights, affine_residual, fit_glottis, model_pulse
from casvoice.inverse.glottis_residual import GlottisResidual
from casvoice.inverse.identifiability import identifiability
from casvoice.inverse.least_squares import ipopt_least_squares
from casvoice.inverse.orbit_pulse import period_harmonic_levels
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
    L, _ = period_harmonic_levels(u, np.zeros((m, 0)), 3)
    assert L[0] == 0 and L[1] == pytest.approx(20 * math.log10(0.5 / 3.0), abs=1e-10)
    rng = np.random.default_rng(0)
    u = u + 0.05 * rng.standard_normal(m)
    Du = rng.standard_normal((m, 2))
    L, dL = period_harmonic_levels(u, Du, 10)
    h = 1e-6
    for j in range(2):
        fd = (period_harmonic_levels(u + h * Du[:, j], Du[:, :0], 10)[0]
              - period_harmonic_levels(u - h * Du[:, j], Du[:, :0], 10)[0]) / (2 * h)
        np.testing.assert_allclose(dL[:, j], fd, rtol=1e-5, atol=1e-6)


def test_the_old_harmonic_levels_path_warns_and_still_works():
    """``glottis_fit.harmonic_levels`` (renamed: spectra's harmonic_levels reads a spectrum's
    peaks, another method) warns, names the new path, and gives the levels of a period."""
    ph = np.arange(64) / 64
    u = np.cos(2 * np.pi * ph) + 0.25 * np.cos(6 * np.pi * ph)
    with pytest.warns(DeprecationWarning, match="orbit_pulse.period_harmonic_levels"):
        from casvoice.inverse.glottis_fit import harmonic_levels
    L, _ = harmonic_levels(u, np.zeros((64, 0)), 3)
    assert L[2] == pytest.approx(20 * math.log10(0.25), abs=1e-10)


# --- the residual's named rows ------------------------------------------------------------

M, K = 40, 6  # the target's phases and harmonics


@pytest.fixture
def synthetic_residual():
    """A residual with every term (shape, spectrum, F0, OQ, mean flow, prior) on a made-up
    orbit, a pulse ψ²(1 − ψ) with random derivatives: no orbit is solved. Each data term is
    off by more than its tolerance, by a different factor."""
    T = 1 / 120.0
    t = np.linspace(0.0, T, 401)
    ph = t / T
    rng = np.random.default_rng(3)
    orb = SimpleNamespace(t=t, flow=2e-3 * ph**2 * (1 - ph), period=T, dt=t[1],
                          d_flow=rng.standard_normal((401, 3)) * 1e-4,
                          d_period=rng.standard_normal(3) * 1e-4)
    phase = np.arange(M) / M
    tg = PulseTarget(phase=phase, shape=np.sin(np.pi * phase) ** 2, spread=np.zeros(M),
                     f0_hz=118.0, period_cv=0.0, oq=0.7, gci_s=np.zeros(9), cycles=8,
                     harmonics_db=np.r_[0.0, -8.0, -15.0, -19.0, -24.0, -30.0])
    # spectrum up to 500 Hz at F0 118 Hz: harmonics 2, 3, 4
    w = FitWeights(shape=0.01, spectrum=0.5, spectrum_max_hz=500.0)
    free = ("k_scale", "g")
    pb = GlottisResidual(GlottisParameters(), free, tg, w, 2e-5, 1e4, np.zeros(9), 1e-4,
                         mean_flow=4e-4)
    pb.delta = 0.01
    x, s, oq = np.array([0.2, -0.1]), 0.37, (0.55, rng.standard_normal(3))
    Jf = rng.standard_normal((3, len(free)))
    r, J = pb.evaluate(orb, Jf, x, s, oq)
    return pb, orb, tg, w, x, s, oq, r, J


def test_the_named_rows_partition_the_residual(synthetic_residual):
    """Each row of the residual is one named term's, in the documented order (shape,
    spectrum 2 … 4, F0, OQ, mean flow, prior), and holds that term computed here by hand:
    the affine misfit by np.polyfit, the levels by np.fft."""
    pb, orb, tg, w, x, s, (q, _), r, J = synthetic_residual
    R = pb.rows
    n_spec = 3
    assert len(r) == M + n_spec + 3 + 2 and J.shape == (len(r), 3)
    # the names cover every row once, in order
    covered = np.concatenate([np.atleast_1d(np.arange(len(r))[R[name]]) for name in R.names])
    np.testing.assert_array_equal(covered, np.arange(len(r)))
    assert R.names == ("shape", "spectrum", "f0", "oq", "mean_flow", "prior")
    # by position, as documented, each term against its own construction
    u, _, _ = model_pulse(orb, tg.phase, s)
    misfit = np.polyval(np.polyfit(u, tg.shape, 1), u) - tg.shape
    np.testing.assert_allclose(r[:M], misfit / (w.shape * math.sqrt(M)), atol=1e-9)
    A = np.abs(np.fft.fft(u))[1 : n_spec + 2]
    levels = 20 * np.log10(A[1:] / A[0])
    np.testing.assert_allclose(r[M : M + n_spec],
                               (levels - tg.harmonics_db[1:4]) / (w.spectrum * math.sqrt(3)),
                               rtol=1e-10)
    i = M + n_spec
    assert r[i] == pytest.approx((orb.period * tg.f0_hz - 1) / w.f0, rel=1e-12)
    assert r[i + 1] == pytest.approx((q + pb.delta - tg.oq) / w.oq, rel=1e-12)
    mean = np.sum(np.diff(orb.t) * (orb.flow[1:] + orb.flow[:-1]) / 2) / orb.period
    assert r[i + 2] == pytest.approx((mean / pb.mean_flow - 1) / w.mean_flow, rel=1e-12)
    np.testing.assert_allclose(r[i + 3 :], x / math.log(w.prior_factor), rtol=1e-12)
    # the prior's Jacobian is the identity over ln(prior_factor), nothing on the shift
    np.testing.assert_allclose(J[i + 3 :], np.c_[np.eye(2), np.zeros(2)] / math.log(3.0))


def test_the_identifiability_reads_the_rows_the_residual_writes(synthetic_residual):
    """Each data term's noise scale is its own misfit (the block's norm for the shape and
    the spectrum) taken from the rows by position; and on a Jacobian made by hand, where
    only F0 sees the first quantity and only the mean flow the second, the posterior's
    standard deviations are the closed-form ones."""
    pb, *_, r, J = synthetic_residual
    vals = {"k_scale": 1.2, "g": 2e-4}
    idf = identifiability(pb.rows, r, J, vals, 3.0)
    i = M + 3
    expect = {"shape": np.linalg.norm(r[:M]), "spectrum": np.linalg.norm(r[M:i]),
              "f0": abs(r[i]), "oq": abs(r[i + 1]), "mean_flow": abs(r[i + 2])}
    assert list(idf.noise_scale) == list(expect)
    for k, v in expect.items():
        assert v > 1 and idf.noise_scale[k] == pytest.approx(v, rel=1e-12), k
    # the closed form: precision (a/σ)² + 1/ln(3)² per quantity
    sp = math.log(3.0)
    r2, J2 = np.full(len(r), 0.5), np.zeros_like(J)
    r2[i], r2[i + 2] = 4.0, 2.0  # the F0 and mean-flow misfits widen their tolerances
    J2[i, 0], J2[i + 2, 1] = 6.0, 3.0
    J2[:M, 2] = 1.0  # the shift, seen by the shape only
    J2[i + 3 :, :2] = np.eye(2) / sp
    idf = identifiability(pb.rows, r2, J2, vals, 3.0)
    for k, (a, noise) in {"k_scale": (6.0, 4.0), "g": (3.0, 2.0)}.items():
        std = 1 / math.sqrt((a / noise) ** 2 + 1 / sp**2)
        assert idf.std_log[k] == pytest.approx(std, rel=1e-10), k
        lo, hi = idf.interval[k]
        assert lo * hi == pytest.approx(vals[k] ** 2) and hi / lo == pytest.approx(
            math.exp(2 * 1.96 * std))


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
