"""analyse_oscillation (issue 9 §2): F0 and regime from ΔW1, with or without closure.

Independent truths: synthetic ΔW1 signals of known frequency and regime, and real runs, where
F0 must match pulse_metrics (from the opening events) when the glottis closes every period,
and must still exist when it does not.
"""

import json
import math
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import pytest

import casvoice
from casvoice.analysis.metrics import pulse_metrics
from casvoice.analysis.oscillation import REGIMES, Oscillation, analyse_oscillation

EPS = 2.5e-5  # ε of the default glottis (m)
F = 123.4  # Hz
W = 2 * np.pi * F
DT = 1e-5  # s
T = np.arange(0.0, 2.0 + DT / 2, DT)  # 2 s: the analysis window (second half) is 1 s
A = 1e-4  # amplitude (m)


@dataclass
class FakeSim:
    """The part of a Simulation that analyse_oscillation reads, built from a known ΔW1."""

    t: np.ndarray
    dW1: np.ndarray
    params: SimpleNamespace = field(default_factory=lambda: SimpleNamespace(eps=EPS))
    switch_times: np.ndarray = field(default_factory=lambda: np.empty(0))
    switch_to_open: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=bool))


def fake(shape, mean=2e-4):
    return FakeSim(T, mean + A * shape)


def window(y):
    return y[T >= T[-1] / 2]


# --- synthetic signals ----------------------------------------------------------------------


def test_cosine_with_ripple_no_closure():
    sim = fake(np.cos(W * T) + 0.2 * np.cos(3 * W * T + 0.4))  # min ≈ 8e-5 m > ε
    o = analyse_oscillation(sim)
    assert o.f0_hz == pytest.approx(F, rel=1e-6)
    assert (o.regime, o.k, o.closes) == ("periodic-no-closure", 1, False)
    assert o.min_dW1 == np.min(window(sim.dW1)) > EPS
    assert o.spread < 1e-4
    assert len(o.periods) == pytest.approx(F * 1.0, abs=2)
    assert np.allclose(o.periods, 1 / F, rtol=1e-4)
    assert not o.no_oscillation


def test_cosine_dipping_below_eps_is_periodic():
    sim = fake(np.cos(W * T) + 0.2 * np.cos(3 * W * T + 0.4), mean=0.5e-4)
    o = analyse_oscillation(sim)
    assert o.f0_hz == pytest.approx(F, rel=1e-6)
    assert (o.regime, o.k, o.closes) == ("periodic", 1, True)
    assert o.min_dW1 < EPS


def test_fast_ripple_is_rejected_by_the_hysteresis():
    # the 11th harmonic (a fifth of the amplitude) makes ΔW1 cross its mean three times per
    # rise
    sim = fake(np.cos(W * T) + 0.2 * np.cos(11 * W * T))
    y = window(sim.dW1) - np.mean(window(sim.dW1))
    raw_up = np.count_nonzero((y[:-1] <= 0) & (y[1:] > 0))
    assert raw_up > 2 * F * 1.0
    o = analyse_oscillation(sim)
    assert o.f0_hz == pytest.approx(F, rel=1e-6)
    assert o.regime == "periodic-no-closure"


def test_a_strong_second_harmonic_is_two_cycles_a_repeat():
    # cos + 1.5 cos(2·): ΔW1 rises through the Schmitt band twice per 1/F, a large and a
    # small cycle in turn. Each is a return through the mean (the Poincaré section's), so
    # the orbit is period-2 at its cycle rate 2F, not periodic at F: the convention of
    # the continuation's period-k orbits (set 1's feed-forward period-2 orbit read F/2
    # at some tubes and F at others under the old autocorrelation recount).
    sim = fake(np.cos(W * T) + 1.5 * np.cos(2 * W * T + 0.5), mean=4e-4)
    o = analyse_oscillation(sim)
    assert (o.regime, o.k) == ("period-k", 2)
    assert o.f0_hz == pytest.approx(2 * F, rel=1e-6)
    p = np.asarray(o.periods)
    assert np.ptp(p) > 1e-2 / F  # the two cycles differ in length ...
    assert np.allclose(p[: len(p) // 2 * 2].reshape(-1, 2).sum(axis=1), 1 / F, rtol=1e-6)


def test_a_weakening_second_cycle_does_not_halve_f0():
    # the family cos + a cos(2·) as a shrinks: while the small cycle still crosses the
    # Schmitt band (a ≥ 1.5 here) the orbit is period-2 at 2F; once it does not (a ≤ 1.3),
    # periodic at F. The old recount read F at a = 1.5, where the autocorrelation at one
    # cycle fell below ACF_CONFIRM, and 2F at a = 2 and 3: F0 jumped by an octave inside
    # one family of orbits.
    for a in (3.0, 2.0, 1.5):
        o = analyse_oscillation(fake(np.cos(W * T) + a * np.cos(2 * W * T + 0.5), mean=4e-4))
        assert (o.regime, o.k, round(o.f0_hz / F, 6)) == ("period-k", 2, 2.0), a
    for a in (1.2, 0.3):
        o = analyse_oscillation(fake(np.cos(W * T) + a * np.cos(2 * W * T + 0.5), mean=4e-4))
        assert (o.regime, o.k, round(o.f0_hz / F, 6)) == ("periodic-no-closure", 1, 1.0), a


@pytest.mark.parametrize("k", [2, 3])
def test_period_k(k):
    # cos(ωt) + 0.3 cos(ωt/k + φ): one crossing per basic cycle 1/F, the whole pattern
    # repeats after k cycles. f0 is defined as the basic cycle's: F, not F/k.
    sim = fake(np.cos(W * T) + 0.3 * np.cos(W * T / k + 0.2))
    o = analyse_oscillation(sim)
    assert (o.regime, o.k) == ("period-k", k)
    assert o.f0_hz == pytest.approx(F, rel=1e-6)
    p = np.asarray(o.periods)
    assert np.ptp(p) > 1e-2 / F  # the cycles differ ...
    m = (len(p) // k) * k
    repeats = p[:m].reshape(-1, k).sum(axis=1)
    assert np.allclose(repeats, k / F, rtol=1e-6)  # ... but every k of them last k/F


def test_two_incommensurate_tones_are_quasi_periodic():
    # F and √2 F (nearest p/q with q ≤ 8 is 7/5: 1.75 Hz away, the window's bin is 1 Hz);
    # the weaker tone at half the amplitude keeps one crossing per cycle of F
    sim = fake(np.cos(W * T) + 0.5 * np.cos(np.sqrt(2) * W * T + 0.3))
    o = analyse_oscillation(sim)
    assert (o.regime, o.k) == ("quasi-periodic", 0)
    assert o.f0_hz == pytest.approx(F, rel=1e-3)  # mean crossing rate, over a finite window
    assert o.spread > 1e-2


def test_commensurate_tones_are_not_quasi_periodic():
    # F and 3F/2: a period of 2/F, whatever the regime name, not quasi-periodic
    sim = fake(np.cos(W * T) + 0.5 * np.cos(1.5 * W * T + 0.3))
    o = analyse_oscillation(sim)
    assert o.regime in ("period-k", "periodic-no-closure")
    assert o.regime != "quasi-periodic"


def test_noise_is_irregular():
    rng = np.random.default_rng(1)
    o = analyse_oscillation(fake(rng.standard_normal(len(T))))
    assert (o.regime, o.k) == ("irregular", 0)
    assert math.isnan(o.f0_hz)
    # low-passed noise (moving average over 2 ms): smooth crossings, still irregular
    smooth = np.convolve(rng.standard_normal(len(T)), np.ones(200) / 20, "same")
    assert analyse_oscillation(fake(smooth)).regime == "irregular"


@pytest.mark.parametrize("amplitude", [0.0, 1e-10])
def test_constant_is_steady(amplitude):
    sim = FakeSim(T, 2e-4 + amplitude * np.cos(W * T))
    o = analyse_oscillation(sim)
    assert (o.regime, o.k, o.closes, o.periods) == ("steady", 0, False, ())
    assert o.no_oscillation
    assert math.isnan(o.f0_hz)
    assert o.min_dW1 == pytest.approx(2e-4)
    d = o.to_dict()
    assert d["f0_hz"] is None and d["spread"] is None and d["no_oscillation"] is True
    json.dumps(d, allow_nan=False)


def test_to_dict_and_skip():
    sim = fake(np.cos(W * T))
    o = analyse_oscillation(sim, skip=0.5)
    assert isinstance(o, Oscillation) and o.regime in REGIMES
    assert o.window_s == (0.5, pytest.approx(2.0))
    d = json.loads(json.dumps(o.to_dict(), allow_nan=False))
    assert d["regime"] == "periodic-no-closure" and d["k"] == 1
    assert d["f0_hz"] == pytest.approx(F, rel=1e-6)
    assert len(d["periods"]) == len(o.periods) == pytest.approx(1.5 * F, abs=2)
    with pytest.raises(AttributeError):  # frozen
        o.f0_hz = 1.0


# --- real simulations -----------------------------------------------------------------------


@pytest.mark.parametrize("preset", ["glottis", "feedback"])
def test_closing_runs_agree_with_pulse_metrics(preset):
    # measured: relative difference 4e-16 (glottis), 2.7e-7 (feedback, tract ripple)
    sim = casvoice.simulate(preset, duration=0.5)
    o, m = analyse_oscillation(sim), pulse_metrics(sim)
    assert m.periods >= 20
    assert o.f0_hz == pytest.approx(m.f0_hz, rel=1e-4)
    assert (o.regime, o.k, o.closes) == ("periodic", 1, True)
    assert o.min_dW1 < sim.params.eps
    assert o.spread < 1e-4


def test_oscillation_without_closure():
    # p_sub = 280 Pa, glottis alone: the folds oscillate but ΔW1 stays above ε (smallest
    # ≈ 28 µm against ε = 25 µm), so there are no openings and pulse_metrics has no F0.
    # measured: f0 = 99.34 Hz, min ΔW1 = 2.849e-5 m, period spread 4e-7
    sim = casvoice.simulate(
        casvoice.GlottisParameters(p_sub=280.0), duration=0.6, scheme="accurate"
    )
    assert math.isnan(pulse_metrics(sim).f0_hz)
    o = analyse_oscillation(sim)
    assert (o.regime, o.k, o.closes) == ("periodic-no-closure", 1, False)
    assert o.min_dW1 == pytest.approx(2.8e-5, rel=0.03)
    assert o.min_dW1 > sim.params.eps
    assert 90.0 < o.f0_hz < 110.0
    assert len(o.periods) >= 25
