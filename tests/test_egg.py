"""``casvoice.analysis.egg``: the EGG's closures, openings, open and contact quotients on a
synthetic contact waveform of known instants, the two real EGG recordings of tests/data
(Praat's ``aaaa02`` and ``s_egg_test``) against their microphones, the named errors, and the
delay and comparison of acoustic instants with the EGG's."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.io import wavfile

from casvoice.analysis.egg import (
    compare_with_egg,
    contact_criterion,
    egg_analysis,
    egg_delay,
    looks_like_egg,
)
from casvoice.errors import DataFileError, ParameterError

DATA = Path(__file__).parent / "data"
FS = 20000.0
RISE, FALL = 0.3e-3, 1.0e-3  # durations (s) of the raised-cosine closing and opening edges


def _edge(t, centre, width):
    """A raised-cosine step from 0 to 1 centred at ``centre`` (s), ``width`` s long: its
    derivative is a sine arch, symmetric about the centre, where it peaks."""
    u = np.clip((t - centre) / width + 0.5, 0.0, 1.0)
    return 0.5 * (1 - np.cos(np.pi * u))


def synthetic_egg(seed=0, dur=0.5, f0=140.0, jitter=0.01, double=False, noise=2e-3):
    """A contact waveform (positive = contact, amplitude 1) of known instants: per cycle k a
    closing edge centred at c_k (RISE long; with ``double``, a step of 0.4 at c_k − 0.3 ms
    and one of 0.6 at c_k, each 0.15 ms long), a flat contact, an opening edge centred at
    o_k = c_{k+1} − OQ_k T_k (FALL long), and no contact until the next closure. Periods
    vary by ``jitter`` (relative standard deviation), OQ_k uniformly in 0.55–0.65; a drift
    (a 1.5 Hz sine of 0.5 and a ramp of 0.8 per s) and white noise are added.
    Returns (t, egg, c, o, oq): c the closures, o and oq those of the cycles c_k → c_{k+1}."""
    rng = np.random.default_rng(seed)
    n = int(dur * f0) + 2
    T = (1 + jitter * rng.standard_normal(n)) / f0
    c = 0.02 + np.concatenate([[0.0], np.cumsum(T[:-1])])
    c = c[c < dur - 0.02]
    oq = rng.uniform(0.55, 0.65, len(c) - 1)
    o = c[1:] - oq * np.diff(c)
    t = np.arange(int(round(dur * FS))) / FS
    x = np.zeros_like(t)
    for ck in c:
        if double:
            x += 0.4 * _edge(t, ck - 0.3e-3, 0.15e-3) + 0.6 * _edge(t, ck, 0.15e-3)
        else:
            x += _edge(t, ck, RISE)
    for ok in o:
        x -= _edge(t, ok, FALL)
    x -= _edge(t, c[-1] + 0.6 / f0, FALL)  # the last closure opens too
    x += 0.5 * np.sin(2 * np.pi * 1.5 * t + 0.3) + 0.8 * t + noise * rng.standard_normal(len(t))
    return t, x, c, o, oq


def _match(found, truth):
    """Index of the nearest element of the sorted ``truth`` to each of ``found``."""
    i = np.clip(np.searchsorted(truth, found), 1, len(truth) - 1)
    return np.where(np.abs(found - truth[i - 1]) <= np.abs(truth[i] - found), i - 1, i)


@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_instants_and_quotients(seed):
    """GCIs within a quarter of a sample (12.5 µs at 20 kHz; measured ≤ 0.03 sample) of the
    constructed closures, every cycle found, OQ within 0.01 of the construction (measured
    ≤ 0.001), and CQ at the 35 % level within 0.01 of its analytic value (measured ≤ 0.007,
    the smoothing widening the edges): the edges cross 35 % of the amplitude at
    c_k − RISE s/π and o_k + FALL s/π, s = asin(1 − 2·0.35), so
    CQ_k = (o_k − c_k + (RISE + FALL) s/π)/T_k."""
    _, x, c, o, oq = synthetic_egg(seed)
    egg = egg_analysis(x, FS)
    assert egg.polarity == 1 and not egg.flipped and egg.notes == []
    assert len(egg) == len(c) - 1  # every cycle c_k → c_{k+1}, none left out
    k = _match(egg.gci_s, c)
    assert np.array_equal(k, np.arange(len(c) - 1))
    assert np.max(np.abs(egg.gci_s - c[k])) < 0.25 / FS
    assert np.max(np.abs(egg.goi_s - o[k])) < 0.01 * np.min(np.diff(c))
    assert np.max(np.abs(egg.oq - oq[k])) < 0.01
    s = np.arcsin(1 - 2 * 0.35)
    cq_true = (o[k] - c[k] + (RISE + FALL) * s / np.pi) / np.diff(c)[k]
    assert egg.criterion == "35%"
    assert np.max(np.abs(egg.cq - cq_true)) < 0.01
    summary = json.loads(json.dumps(egg.summary()))  # JSON-ready as it is
    assert summary["oq"]["median"] == pytest.approx(np.median(oq[k]), abs=0.01)
    assert summary["cq"]["median"] == pytest.approx(np.median(cq_true), abs=0.01)
    assert summary["polarity"] == "positive"
    assert summary["f0_hz"] == pytest.approx(1 / np.median(np.diff(c)), rel=1e-3)


def test_other_criteria_are_other_levels():
    """The 25 %, 3:7 (30 %) and 50 % levels against the same analytic crossing times
    (measured ≤ 0.008)."""
    _, x, c, o, _ = synthetic_egg(2)
    for name, level in (("25%", 0.25), ("3:7", 0.30), (0.5, 0.5)):
        egg = egg_analysis(x, FS, criterion=name)
        k = _match(egg.gci_s, c)
        s = np.arcsin(1 - 2 * level)
        cq_true = (o[k] - c[k] + (RISE + FALL) * s / np.pi) / np.diff(c)[k]
        assert np.max(np.abs(egg.cq - cq_true)) < 0.01, name
    assert contact_criterion("3:7") == ("3:7", 0.3)
    assert contact_criterion(0.5) == ("50%", 0.5)


def test_double_closure_peak_counted_once():
    """Two closing steps 0.3 ms apart (0.4 then 0.6 of the amplitude): the dEGG has two
    peaks per closure, yet each closure is one GCI, at the main (second) step, and a note
    counts the double peaks."""
    t, x, c, _, oq = synthetic_egg(3, double=True)
    d = np.gradient(x, t)
    near = np.abs(t[:, None] - c[None, 5:8]).min(axis=1) < 0.5e-3  # premise: two peaks
    peaks = np.flatnonzero((d[1:-1] > d[:-2]) & (d[1:-1] > d[2:]) & (d[1:-1] > 500)) + 1
    assert np.sum(near[peaks]) == 6
    egg = egg_analysis(x, FS)
    assert len(egg) == len(c) - 1 and len(egg.all_gci_s) == len(c)
    assert np.max(np.abs(egg.gci_s - c[:-1])) < 0.02e-3
    assert any("double closure" in n and n.startswith(f"{len(c)} ") for n in egg.notes)
    assert np.max(np.abs(egg.oq - oq)) < 0.01


def test_inverted_egg_is_flipped():
    """An EGG recorded 'contact = down' is found inverted, flipped with a note, and gives
    the same instants; polarity −1 flips it without a note; forcing +1 on it keeps it as it
    is (its openings taken for closures), with a note saying so."""
    _, x, c, _, oq = synthetic_egg(4)
    egg = egg_analysis(-x, FS)
    assert egg.flipped and egg.polarity == -1 and egg.summary()["polarity"] == "inverted"
    assert any("inverted" in n for n in egg.notes)
    assert np.max(np.abs(egg.gci_s - c[:-1])) < 0.25 / FS
    assert np.max(np.abs(egg.oq - oq)) < 0.01
    forced = egg_analysis(-x, FS, polarity=-1)
    assert not forced.flipped and forced.polarity == -1 and forced.notes == []
    assert np.allclose(forced.gci_s, egg.gci_s)
    kept = egg_analysis(x, FS, polarity=1)
    assert kept.notes == [] and np.allclose(kept.gci_s, egg.gci_s)
    wrong = egg_analysis(-x, FS, polarity=1)  # the openings taken for closures, as asked
    assert wrong.polarity == 1 and any("may be openings" in n for n in wrong.notes)
    assert np.median(np.abs(wrong.oq - oq[: len(wrong)])) > 0.1
    ok, why = looks_like_egg(-x, FS)
    assert ok and "inverted" in why


def _recording(name):
    r, x = wavfile.read(DATA / name)
    return float(r), x


def _mic_period(mic, fs, start_s, period_s):
    """The microphone's own period near one EGG cycle: the lag (within ±30 % of the EGG's
    period) that best correlates one period of the sound from ``start_s`` with the next,
    parabola-refined (NaN at the search's edge)."""
    a, n = int(round(start_s * fs)), int(round(period_s * fs))
    seg = mic[a : a + n]
    lags = np.arange(int(0.7 * n), int(1.3 * n) + 1)
    if a + lags[-1] + n + 1 > len(mic):
        return np.nan
    nxt = np.stack([mic[a + m : a + m + n] for m in lags])
    corr = nxt @ seg / np.sqrt(np.sum(nxt**2, axis=1) * np.dot(seg, seg))
    k = int(np.argmax(corr))
    if k in (0, len(lags) - 1):
        return np.nan
    p, q, r = corr[k - 1 : k + 2]
    return (lags[k] + 0.5 * (p - r) / (p - 2 * q + r)) / fs


def _acf_period(x, fs, fmin=60.0, fmax=500.0):
    """The period (s) at the largest (biased) autocorrelation of x between 1/fmax and
    1/fmin, parabola-refined."""
    x = x - x.mean()
    r = np.fft.irfft(np.abs(np.fft.rfft(x, 2 * len(x))) ** 2)[: len(x)]
    lo = int(fs / fmax)
    k = lo + int(np.argmax(r[lo : int(fs / fmin) + 1]))
    p, q, s = r[k - 1 : k + 2]
    return (k + 0.5 * (p - s) / (p - 2 * q + s)) / fs


# (file, EGG channel, microphone channel, the EGG OQ median)
RECORDINGS = [("aaaa02_excerpt.wav", 1, 0, 0.62), ("s_egg_test_excerpt.wav", 0, 1, 0.61)]


@pytest.mark.parametrize(("name", "egg_ch", "mic_ch", "reported_oq"), RECORDINGS)
def test_real_egg_against_its_microphone(name, egg_ch, mic_ch, reported_oq):
    """F0 of the EGG's cycles within 1 % of the microphone's own periods (the sound's
    cycle-to-cycle correlation lag at each EGG cycle; measured 0.03 % and 0.2 % apart in
    median, 0.2 % and 0.5 % per cycle), the EGG OQ median in a physiological range and
    within 0.05 of the issue's values (measured 0.640 and 0.609), positive polarity, and
    CQ at 35 % within 0.3–0.7 (measured 0.61 and 0.42)."""
    fs, x = _recording(name)
    egg = egg_analysis(x[:, egg_ch], fs)
    mic = x[:, mic_ch].astype(float)
    assert egg.polarity == 1 and not egg.flipped
    mic_T = np.array([_mic_period(mic, fs, g, T) for g, T in zip(egg.gci_s, egg.period_s)])
    ok = np.isfinite(mic_T)
    assert ok.mean() > 0.9
    assert 1 / np.median(egg.period_s[ok]) == pytest.approx(1 / np.median(mic_T[ok]), rel=0.01)
    assert np.median(np.abs(mic_T[ok] / egg.period_s[ok] - 1)) < 0.01
    summary = egg.summary()
    assert 0.3 < summary["oq"]["q1"] <= summary["oq"]["median"] <= summary["oq"]["q3"] < 0.9
    assert summary["oq"]["median"] == pytest.approx(reported_oq, abs=0.05)
    assert 0.3 < summary["cq"]["median"] < 0.7


def test_steady_vowel_f0_agrees_with_microphone_autocorrelation():
    """On aaaa02's steady /a/: the EGG's F0 within 1 % of the microphone's over the whole
    span, by the autocorrelation peak (measured 200.9 against 200.4 Hz)."""
    fs, x = _recording("aaaa02_excerpt.wav")
    egg = egg_analysis(x[:, 1], fs)
    assert egg.f0_hz == pytest.approx(1 / _acf_period(x[:, 0].astype(float), fs), rel=0.01)


@pytest.mark.parametrize(("name", "egg_ch", "mic_ch", "reported_oq"), RECORDINGS)
def test_egg_channel_looks_like_egg_and_microphone_does_not(name, egg_ch, mic_ch, reported_oq):
    fs, x = _recording(name)
    ok, why = looks_like_egg(x[:, egg_ch], fs)
    assert ok, why
    ok, why = looks_like_egg(x[:, mic_ch], fs)
    assert not ok and "speech" in why
    with pytest.raises(DataFileError, match="looks like speech"):
        egg_analysis(x[:, mic_ch], fs)


def test_speech_recordings_are_not_egg():
    """The two CMU ARCTIC excerpts (speech only) are refused as speech."""
    for name in ("arctic_a0007_excerpt.wav", "arctic_a0009_excerpt.wav"):
        fs, x = _recording(name)
        ok, why = looks_like_egg(x, fs)
        assert not ok and "speech" in why, name


def test_named_errors_on_bad_channels():
    fs, x = _recording("s_egg_test_excerpt.wav")
    egg_ch = x[:, 0]
    rng = np.random.default_rng(0)
    flat = np.full(len(egg_ch), 1200, np.int16) + rng.integers(-1, 2, len(egg_ch)).astype(np.int16)
    with pytest.raises(DataFileError, match="flat"):
        egg_analysis(flat, fs)
    clipped = np.clip(egg_ch.astype(np.int32) * 8, -32768, 32767).astype(np.int16)
    assert np.mean(np.abs(clipped.astype(int)) >= 32767) > 0.1  # premise: mostly railed
    with pytest.raises(DataFileError, match="clipped"):
        egg_analysis(clipped, fs)
    with pytest.raises(DataFileError, match="aperiodic"):
        egg_analysis(rng.standard_normal(len(egg_ch)), fs)
    # two whole cycles: from 30 % of a period before one closure to 30 % after the third
    egg = egg_analysis(egg_ch, fs)
    g, T = egg.gci_s[5], egg.period_s[5]
    span = egg_ch[int((g - 0.3 * T) * fs) : int((egg.gci_s[7] + 0.3 * T) * fs)]
    with pytest.raises(DataFileError, match="fewer than 3 whole cycles"):
        egg_analysis(span, fs)
    ok, why = looks_like_egg(span, fs)
    assert not ok and "fewer than 3" in why
    one = egg_ch[int((g - 0.3 * T) * fs) : int((egg.gci_s[6] + 0.3 * T) * fs)]
    with pytest.raises(DataFileError, match="3 whole cycles in the EGG channel: 2 closures"):
        egg_analysis(one, fs)


def test_bad_options():
    _, x, *_ = synthetic_egg(0, dur=0.1)
    for kwargs, match in (
        ({"criterion": "40 percent"}, "criterion"),
        ({"criterion": 1.2}, "level"),
        ({"polarity": 0}, "polarity"),
        ({"fmin": 300.0, "fmax": 200.0}, "fmin"),
        ({"fmax": 5000.0}, "fmax"),
    ):
        with pytest.raises(ParameterError, match=match):
            egg_analysis(x, FS, **kwargs)


def test_delay_recovered_from_jittered_instants():
    """A known delay (0.85 ms) added to a copy of the EGG's closures, with ±0.05 ms of
    jitter, 6 % of them missing and 8 spurious instants added: recovered within 0.02 ms."""
    _, x, *_ = synthetic_egg(5, dur=1.0)
    egg = egg_analysis(x, FS)
    rng = np.random.default_rng(1)
    ac = egg.all_gci_s + 0.85e-3 + rng.uniform(-0.05e-3, 0.05e-3, len(egg.all_gci_s))
    ac = np.delete(ac, rng.choice(len(ac), int(0.06 * len(ac)), replace=False))
    ac = np.sort(np.concatenate([ac, rng.uniform(0, 1.0, 8)]))
    assert egg_delay(egg.all_gci_s, ac) == pytest.approx(0.85e-3, abs=0.02e-3)
    assert egg_delay(egg.all_gci_s, ac - 1.7e-3) == pytest.approx(-0.85e-3, abs=0.02e-3)
    with pytest.raises(ParameterError, match="simultaneous"):
        egg_delay(egg.all_gci_s, egg.all_gci_s + 0.5 / 140.0, max_delay_s=0.5e-3)


def test_compare_with_egg_reports_known_offsets():
    """Acoustic pulses made from the EGG's cycles with a delay of 1 ms, GCIs jittered by
    ±0.03 ms, GOIs 0.2 ms late and OQs 0.03 low, 10 % of them missing: the comparison
    recovers the delay, the offsets and the matched share."""
    _, x, *_ = synthetic_egg(6, dur=1.0)
    egg = egg_analysis(x, FS)
    rng = np.random.default_rng(2)
    keep = np.sort(rng.choice(len(egg), int(0.9 * len(egg)), replace=False))
    end = (egg.gci_s + egg.period_s)[keep]  # each pulse closes where its EGG cycle ends
    gci = end + 1e-3 + rng.uniform(-0.03e-3, 0.03e-3, len(keep))
    goi = egg.goi_s[keep] + 1e-3 + 0.2e-3
    oq = egg.oq[keep] - 0.03
    res = compare_with_egg(egg, gci, goi, oq)
    assert res["delay_s"] == pytest.approx(1e-3, abs=0.02e-3)
    assert res["matched_cycles"] == len(keep) and res["egg_cycles"] == len(egg)
    assert res["matched_share"] == pytest.approx(len(keep) / len(egg))
    assert abs(res["gci_error_ms"]["median"]) < 0.02
    assert res["gci_error_ms"]["q3"] - res["gci_error_ms"]["q1"] < 0.04
    assert res["goi_error_ms"]["median"] == pytest.approx(0.2, abs=0.02)
    assert res["oq_error"]["median"] == pytest.approx(-0.03, abs=1e-9)
    assert res["oq_error"]["median_abs"] == pytest.approx(0.03, abs=1e-9)
    only_gci = compare_with_egg(egg, gci, delay_s=1e-3)
    assert only_gci["goi_error_ms"]["median"] is None and only_gci["delay_s"] == 1e-3
    with pytest.raises(ParameterError, match="one per pulse"):
        compare_with_egg(egg, gci, goi[:-1])
