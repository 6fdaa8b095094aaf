"""The coupled glottis + Webster tract: oracle, feed-forward identity, power balance, spectra."""

import numpy as np
import pytest

from casvoice.analysis.metrics import pulse_metrics
from casvoice.analysis.spectra import spectrum
from casvoice.engines import simulate
from casvoice.engines.reference import simulate_reference
from casvoice.errors import DivergenceError, ParameterError, StepSizeError
from casvoice.presets import PRESETS
from casvoice.tract.fem import energy
from casvoice.tract.geometry import load
from casvoice.tract.resonances import resistive


@pytest.mark.parametrize("name", ["feedforward", "feedback"])
def test_compiled_coupled_thesis_matches_numpy_oracle(name):
    """Same algorithm; the oracle solves (3.19) with dense LU, the engine with banded LDLᵀ."""
    m = PRESETS[name]
    sim = simulate(m, duration=0.1)
    ref = simulate_reference(m.parameters, 0.1, 2e-5, m.initial_state,
                             tract=m.system(), pc_gain=m.pc_gain())
    t, x, mode, sig = ref.t, ref.x, ref.mode, {"p_c": ref.p_c, "p_mouth": ref.p_mouth}
    assert sim.t.shape == t.shape
    np.testing.assert_array_equal(sim.mode, mode)
    assert np.max(np.abs(sim.x - x) / np.max(np.abs(x), axis=0)) < 1e-9
    for key in ("p_c", "p_mouth"):
        ref = sig[key]
        assert np.max(np.abs(getattr(sim, key) - ref)) < 1e-8 * np.max(np.abs(ref))


def test_feedforward_glottis_equals_glottis_alone():
    """Without feedback the tract cannot act on the folds: the glottis-only run with the
    geometry's lumped constants gives the same trajectory, to rounding."""
    m = PRESETS["feedforward"]
    cs = simulate(m, duration=0.3)
    gs = simulate(m.parameters, duration=0.3, x0=m.initial_state)
    np.testing.assert_array_equal(cs.mode, gs.mode)
    np.testing.assert_allclose(cs.x, gs.x, rtol=0, atol=1e-12 * np.max(np.abs(gs.x)))


def _numerical_loss(sim):
    """(supplied − dissipated − stored) / supplied: the energy the time stepping lost."""
    e = sim.end
    stored = energy(e["xi"], e["mu"], sim.system.arrays)
    assert e["work_supplied"] > 0 and e["work_dissipated"] > 0 and stored > 0
    return (e["work_supplied"] - e["work_dissipated"] - stored) / e["work_supplied"]


@pytest.mark.parametrize("name", ["feedforward", "feedback"])
def test_discrete_power_balance(name):
    """Crank–Nicolson (the thesis scheme's tract): stored acoustic energy = work of the
    glottal flow on the tract − mouth dissipation, exactly, with the work summed from the
    per-step outputs alone (shortened steps included)."""
    sim = simulate(PRESETS[name], duration=0.1, scheme="thesis")
    assert abs(_numerical_loss(sim)) < 1e-9


def test_trbdf2_tract_loses_energy_only_to_unresolved_modes():
    """The accurate scheme's TR-BDF2 tract is dissipative, not conservative: the lost share
    is positive and shrinks faster than Δt² (it is the part of the closure's broadband
    excitation above what Δt resolves; measured 1.2 % at 2e-5 s, 0.14 % at 1e-5 s)."""
    loss = [_numerical_loss(simulate(PRESETS["feedback"], duration=0.1, dt=dt,
                                     scheme="accurate")) for dt in (2e-5, 1e-5)]
    assert 0 < loss[1] < loss[0] < 0.03
    assert loss[0] / loss[1] > 4


@pytest.fixture(scope="module")
def uniform_feedforward():
    """Feed-forward through a uniform tube (0.17 m, 3 cm²), whose resonances are known."""
    m = PRESETS["feedforward"].with_(geometry=load("uniform", 0.17, 3e-4))
    return simulate(m, duration=0.4, scheme="accurate")


def test_mouth_spectrum_is_harmonic():
    """Feed-forward through the default tract: a periodic voice, so every strong spectral
    peak of the mouth pressure lies at a multiple of F0. (The uniform 3 cm² tube's
    oscillation is slowly modulated, ~14 Hz sidebands, so it is not used here.)"""
    sim = simulate(PRESETS["feedforward"], duration=0.5)
    f0 = pulse_metrics(sim, skip=0.15).f0_hz
    f, level = spectrum(sim.t, sim.p_mouth, sim.dt, skip=0.15)
    df = f[1] - f[0]
    peaks = [i for i in range(1, len(f) - 1)
             if level[i] > -40 and level[i] >= level[i - 1] and level[i] >= level[i + 1] and f[i] < 4000]
    assert len(peaks) >= 10
    for i in peaks:  # every strong peak sits on a multiple of F0 (within a bin and the F0 estimate)
        k = round(f[i] / f0)
        assert abs(f[i] - k * f0) <= df + k * 0.002 * f0


def test_mouth_spectrum_envelope_peaks_at_tract_resonances(uniform_feedforward):
    """|P_mouth / U_glottis| at the harmonics peaks at the harmonic nearest each resistive
    resonance (quarter-wave tube: F1 ≈ 504 Hz, F2 ≈ 1513 Hz)."""
    sim = uniform_feedforward
    f0 = pulse_metrics(sim, skip=0.15).f0_hz
    fp, lp = spectrum(sim.t, sim.p_mouth, sim.dt, skip=0.15)
    fu, lu = spectrum(sim.t, sim.flow, sim.dt, skip=0.15)
    k = np.arange(1, int(2200 / f0))
    ratio = np.array([np.max(lp[np.abs(fp - kk * f0) < f0 / 4]) - np.max(lu[np.abs(fu - kk * f0) < f0 / 4])
                      for kk in k])
    res = resistive(sim.system, count=2).frequencies_hz
    assert abs(res[0] - 343 / (4 * 0.17)) < 3
    for F, band in ((res[0], k * f0 < 1000), (res[1], (k * f0 > 1000) & (k * f0 < 2200))):
        best = k[band][np.argmax(ratio[band])] * f0
        assert abs(best - F) <= 0.5 * f0 + 1, (best, F)


def test_fast_closure_thesis_says_so_accurate_simulates():
    """A uniform 3 cm² tube with feedback closes faster than ε per reference step."""
    m = PRESETS["feedback"].with_(geometry=load("uniform", 0.17, 3e-4))
    with pytest.raises(StepSizeError, match="dt <=") as exc:
        simulate(m, duration=0.1)
    assert exc.value.suggested_dt < 2e-5
    sim = simulate(m, duration=0.2, scheme="accurate")
    assert pulse_metrics(sim, skip=0.1).periods >= 5
    assert np.all(np.isfinite(sim.p_mouth))


def test_nan_in_a_coupled_run_is_reported():
    """A finite start whose first step overflows (inf, then NaN) is a divergence; a NaN in
    the initial state itself is a bad argument, named as such."""
    m = PRESETS["feedback"]
    x0 = m.initial_state.copy()
    x0[5] = 1e300
    with pytest.raises(DivergenceError, match="diverged"):
        simulate(m.with_(initial_state=x0), duration=0.01)
    x0[5] = np.nan
    with pytest.raises(ParameterError, match="dw12"):
        simulate(m.with_(initial_state=x0), duration=0.01)


def test_curvature_and_feedback_change_the_voice():
    """Feedback acts on the folds (F0 moves); the oe preset runs in both modes."""
    ff = pulse_metrics(simulate(PRESETS["feedforward"].with_(b11=0.065, b12=0.065, b21=0.065,
                                                             b22=0.065), duration=0.3))
    fb = pulse_metrics(simulate(PRESETS["feedback"], duration=0.3))
    assert ff.periods > 10 and fb.periods > 10
    assert abs(fb.f0_hz - ff.f0_hz) > 0.5


def test_decimated_snapshots_match_the_signals():
    """Snapshots of the tract state (every 250 steps) agree with the per-step pressures."""
    sim = simulate(PRESETS["feedback"], duration=0.05)
    snap = sim.snapshots
    assert len(snap["t"]) == int(0.05 / (250 * 2e-5)) and snap["mu"].shape[1] == 101
    k = np.searchsorted(sim.t, snap["t"])
    np.testing.assert_array_equal(sim.t[k], snap["t"])
    scale = np.max(np.abs(sim.p_c))
    np.testing.assert_allclose(snap["mu"][:, 0], sim.p_c[k], rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(snap["mu"][:, -1], sim.p_mouth[k], rtol=0, atol=1e-12 * scale)


def test_accurate_coupled_engine_is_second_order():
    """With p_c extrapolated over the step the accurate coupled scheme converges at the
    order of its TR-BDF2 tract, 2 (holding p_c gave ≈ 1.4, tending to 1). Fold
    positions over 20 ms of feedback/oe on the 20 µs grid, against Δt = 2.5e-7 s."""
    m = PRESETS["feedback"]

    def positions(dt):
        s = simulate(m, duration=0.02, dt=dt, scheme="accurate")
        return s.x[:: int(round(2e-5 / dt)), :4]

    ref = positions(2.5e-7)
    errs = []
    for dt in (5e-6, 2.5e-6, 1.25e-6):
        x = positions(dt)
        k = min(len(x), len(ref))
        errs.append(np.max(np.abs(x[:k] - ref[:k])) / np.max(np.abs(ref)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 1.8) & (orders < 2.3)), (errs, orders)
