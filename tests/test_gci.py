"""Glottal closure and opening instants (casvoice.analysis.gci, issue 10 §2) against the
known instants of synthetic LF trains: on the clean flow, and on the flow IAIF recovers from
vowels through known resonances (the construction of tests/test_iaif_files.py)."""

import numpy as np
import pytest
from scipy import signal

from casvoice.analysis.audio import _resample as resample
from casvoice.analysis.gci import glottal_instants
from casvoice.analysis.pulses import LFPulse
from casvoice.analysis.speech import speech_iaif

FORMANTS = [(500.0, 60.0), (1500.0, 90.0), (2500.0, 120.0), (3500.0, 160.0)]
SHAPE = (0.45, 0.6, 0.02)  # tp, te, ta as fractions of each period


def all_pole(formants, fs):  # as in tests/test_iaif.py
    a = np.array([1.0])
    for f, b in formants:
        r, th = np.exp(-np.pi * b / fs), 2 * np.pi * f / fs
        a = np.convolve(a, [1, -2 * r * np.cos(th), r * r])
    return a


def lf_train(f0, fs, dur=0.6, jitter=0.01, seed=0, shape=SHAPE):
    """LF pulses of ``shape`` (fractions of each period, which is a whole number of samples
    varying by ``jitter``); returns the flow, the openings and the closures te (s)."""
    rng = np.random.default_rng(seed)
    parts, opens, n = [], [], 0
    while n < dur * fs:
        m = int(round((1 + jitter * rng.standard_normal()) / f0 * fs))
        T = m / fs
        lf = LFPulse(shape[0] * T, shape[1] * T, shape[2] * T, T)
        parts.append(lf.flow(np.arange(m) / fs))
        opens.append(n / fs)
        n += m
    opens = np.array(opens + [n / fs])
    return np.concatenate(parts), opens[:-1], opens[:-1] + shape[1] * np.diff(opens)


def lf_vowel(f0, fs=16000.0, snr_db=30.0, seed=0, **options):
    """The train through the four resonances and a lip radiation (1 − 0.99 z⁻¹), white
    noise at ``snr_db``, peak 0.5 (tests/test_iaif_files.py); returns (pressure, opens, te)."""
    U, opens, te = lf_train(f0, fs, seed=seed, **options)
    p = signal.lfilter([1, -0.99], [1.0], signal.lfilter([1.0], all_pole(FORMANTS, fs), U))
    rng = np.random.default_rng(100 + seed)
    p += rng.standard_normal(len(p)) * np.sqrt(np.mean(p**2) / 10 ** (snr_db / 10))
    return 0.5 * p / np.max(np.abs(p)), opens, te


def gci_hits(found, true, tol=2.5e-4, edge=0.05):
    """Share of the true closures (away from the ends) with a found one within ``tol`` s,
    and the count of found ones per true one there."""
    inner = true[(true > true[0] + edge) & (true < true[-1] - edge)]
    j = np.clip(np.searchsorted(found, inner), 1, len(found) - 1)
    err = np.minimum(np.abs(found[j] - inner), np.abs(found[j - 1] - inner))
    count = np.sum((found > inner[0] - 2.5e-3) & (found < inner[-1] + 2.5e-3))
    return float(np.mean(err < tol)), count / len(inner), err


@pytest.mark.parametrize("f0", [100.0, 200.0, 300.0])
def test_clean_lf_flow_instants_exact_to_a_sample(f0):
    """On the LF flow itself (10 kHz, 1 % jitter): every closure te found, within a sample
    (measured ≤ 0.74 samples: the parabola leans to the slow side of the cusp at te), one per
    pulse; the openings within 2 % of T of the LF opening (measured ≤ 1.3 %)."""
    fs = 10000.0
    U, opens, te = lf_train(f0, fs)
    g = glottal_instants(U, fs)  # F0 by YIN on the flow, as for a model's flow
    assert len(g.all_gci_s) >= len(te) - 3  # the voiced frames end before the signal
    j = np.argmin(np.abs(g.all_gci_s[:, None] - te[None, :]), axis=1)
    assert len(np.unique(j)) == len(j)
    np.testing.assert_array_less(np.abs(g.all_gci_s - te[j]), 1 / fs)
    k = np.searchsorted(opens, g.gci_s) - 1  # the opening of each whole pulse
    T = np.diff(np.append(opens, opens[-1] + 1 / f0))[k]
    np.testing.assert_array_less(np.abs(g.goi_s - opens[k]) / T, 0.02)
    np.testing.assert_allclose(g.period_s, T, rtol=0.03)
    # a scalar F0 guide (the whole signal one run) finds the same closures, and maybe more
    other = glottal_instants(U, fs, f0).all_gci_s
    assert np.abs(other[:, None] - g.all_gci_s[None, :]).min(axis=0).max() < 1e-9


@pytest.mark.parametrize("f0", [100.0, 200.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_gci_of_recovered_flow(f0, seed):
    """Vowels at 30 dB SNR, 1 % jitter, made at 16 kHz, analysed at 10 kHz (the command's
    rate): ≥ 95 % of the closures within 0.25 ms (measured 100 %), one found per closure
    (within 5 %). Measured elsewhere: 300 Hz ≥ 98 %, 15 dB 100 % (100 and 200 Hz)."""
    x, _, te = lf_vowel(f0, seed=seed)
    x = resample(x, 16000, 10000)
    res = speech_iaif(x, 10000.0)
    g = glottal_instants(res.flow, res.fs, res.voicing)
    hit, per, err = gci_hits(g.all_gci_s, te)
    assert hit >= 0.95, np.sort(err)[-5:]
    assert per == pytest.approx(1.0, abs=0.05)
    assert np.all(np.diff(g.all_gci_s) > 0.5 / f0)


def test_unvoiced_gap_and_guards():
    """No closure in an unvoiced stretch; parameters checked."""
    from casvoice.errors import ParameterError

    fs = 10000.0
    U, _, _ = lf_train(120.0, fs, dur=0.3)
    x = np.concatenate([U, np.zeros(2000), U])
    from casvoice.analysis.speech import voicing

    g = glottal_instants(x, fs, voicing(x, fs))
    gap = (g.all_gci_s > len(U) / fs + 0.02) & (g.all_gci_s < (len(U) + 2000) / fs - 0.02)
    assert not gap.any() and len(g.all_gci_s) > 60
    with pytest.raises(ParameterError):
        glottal_instants(U, fs, 6000.0)
    with pytest.raises(ParameterError):
        glottal_instants(U[:4], fs, 100.0)
