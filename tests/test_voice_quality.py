"""Voice-quality parameters (casvoice.analysis.voice_quality, issue 10 §2) against truths of
the LF pulse itself — quadrature and FFT of the continuous-time pulse on a fine grid, not the
detector — on the clean flow and on the flow IAIF recovers from a vowel; and the JSON
contract of ``casvoice iaif FILE.wav``."""

import json

import numpy as np
import pytest
from scipy.io import wavfile
from test_gci import SHAPE, lf_train, lf_vowel

from casvoice.analysis.pulses import LFPulse
from casvoice.analysis.speech import speech_iaif
from casvoice.analysis.voice_quality import NAMES, voice_quality
from casvoice.cli import main


def lf_truth(shape=SHAPE, f0=100.0, hrf_max_hz=4000.0, n=1 << 18):
    """The parameters of one LF period (T = 1, Ee = 1; all are scale-free) on n points."""
    tp, te, ta = shape
    lf = LFPulse(tp, te, ta, 1.0)
    t = np.arange(n) / n
    U, E = lf.flow(t), lf.derivative(t)
    f_ac = U.max() - U.min()
    A = 2 * np.abs(np.fft.rfft(U)) / n  # Fourier-series amplitudes A_k of the period
    K = int(min(hrf_max_hz, 0.45 * 16000.0) // f0)
    return {
        "OQ": te,  # LF: open from t = 0 to the closure te
        "ClQ": te - t[np.argmax(U)],
        "SQ": t[np.argmax(U)] / (te - t[np.argmax(U)]),
        "NAQ": f_ac / -E.min(),
        "QOQ": np.mean(U - U.min() > 0.5 * f_ac),
        "H1H2_db": 20 * np.log10(A[1] / A[2]),
        "hrf_childers_db": 10 * np.log10(np.sum(A[2 : K + 1] ** 2) / A[1] ** 2),
        "hrf_amplitude_db": 20 * np.log10(np.sum(A[2 : K + 1]) / A[1]),
    }


def test_truth_is_the_lf_pulse():
    """The quadrature agrees with the closed forms where there are some: the peak at tp,
    the negative peak −Ee at te."""
    tr = lf_truth()
    assert tr["ClQ"] == pytest.approx(0.15, abs=1e-5) and tr["SQ"] == pytest.approx(3.0, rel=1e-4)
    assert tr["NAQ"] == pytest.approx(float(LFPulse(*SHAPE, 1.0).flow(0.45)), rel=1e-4)


@pytest.mark.parametrize("f0", [100.0, 200.0])
def test_clean_flow(f0):
    """The model's flow itself (16 kHz, 1 % jitter, F0 by YIN on the flow): OQ, SQ, NAQ,
    QOQ within 5 % (measured ≤ 4.4 %: the GOI extrapolation lands 1 % of T late, the GCI
    0.7 sample early), ClQ within 8 % (−5.3 % at 200 Hz: the GCI's sample fraction on a
    short phase), H1–H2 within 0.1 dB, both HRFs within 0.3 dB."""
    fs = 16000.0
    U, _, _ = lf_train(f0, fs)
    vq = voice_quality(U, fs)
    med, tr = vq.median(), lf_truth(f0=f0)
    for k in ("OQ", "SQ", "NAQ", "QOQ"):
        assert med[k] == pytest.approx(tr[k], rel=0.05), k
    assert med["ClQ"] == pytest.approx(tr["ClQ"], rel=0.08)  # short: 0.15 T
    assert med["H1H2_db"] == pytest.approx(tr["H1H2_db"], abs=0.1)
    for k in ("hrf_childers_db", "hrf_amplitude_db"):
        assert med[k] == pytest.approx(tr[k], abs=0.3), k
    iqr = vq.iqr()
    assert all(iqr[k] >= 0 for k in NAMES) and iqr["OQ"] < 0.02


@pytest.mark.parametrize("seed", [0, 1])
def test_recovered_flow_at_100_hz(seed):
    """A 100 Hz vowel, 30 dB SNR, 1 % jitter, through the four resonances, analysed at its
    16 kHz: NAQ and OQ within 10 % of the LF's, H1–H2 within 1.5 dB (measured: OQ +5 … 8 %,
    NAQ ≤ 2 %, H1–H2 −0.5 dB). At 10 kHz the derivative's peak, 0.2 ms wide (ta), is
    under-sampled: NAQ +7 … 11 %, OQ −6 %."""
    x, _, _ = lf_vowel(100.0, seed=seed)
    res = speech_iaif(x, 16000.0)
    med, tr = voice_quality(res.flow, res.fs, res.voicing).median(), lf_truth()
    assert med["NAQ"] == pytest.approx(tr["NAQ"], rel=0.10)
    assert med["OQ"] == pytest.approx(tr["OQ"], rel=0.10)
    assert med["H1H2_db"] == pytest.approx(tr["H1H2_db"], abs=1.5)


def test_command_json_contract(tmp_path, capsys):
    """``casvoice iaif FILE --json``: gci_s (from the file's start, inside the span, one per
    period), goi_s (each before a closure), voice_quality and voice_quality_iqr by name, the
    older keys kept."""
    x, _, te = lf_vowel(120.0)
    wav = tmp_path / "v.wav"
    wavfile.write(wav, 16000, x.astype(np.float32))
    assert main(["iaif", str(wav), "--start", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("f0_hz", "formants_hz", "frames", "notes", "voiced_frames", "polarity_flipped"):
        assert key in out
    gci, goi = np.array(out["gci_s"]), np.array(out["goi_s"])
    assert 0.1 <= gci[0] and gci[-1] <= out["end_s"]
    assert len(gci) == pytest.approx(120 * (out["end_s"] - 0.1), rel=0.1)
    assert np.all(np.diff(gci) > 0) and np.all(np.diff(goi) > 0)
    j = np.searchsorted(gci, goi)  # the closure that ends each opening's pulse
    assert np.all(gci[j] - goi < 1 / 120.0)
    assert set(out["voice_quality"]) == set(NAMES) == set(out["voice_quality_iqr"])
    near = np.abs(gci[:, None] - (te[(te > 0.15) & (te < 0.55)])[None, :]).min(axis=0)
    assert np.mean(near < 2.5e-4) >= 0.95
    vq = out["voice_quality"]
    assert 0.4 < vq["OQ"] < 0.8 and 0.05 < vq["NAQ"] < 0.15


@pytest.mark.parametrize("preset", ["glottis", "feedback"])
def test_the_detector_finds_the_models_own_closures(preset):
    """On a model's flow the closure instants are known exactly: the located switches of the
    engine. The detector (the same as for recordings) finds them within 0.1 ms, and the
    model's quotients come out in the physical range."""
    import casvoice as cv
    from casvoice.analysis.voice_quality import simulation_voice_quality

    sim = cv.simulate(preset, duration=0.6, scheme="accurate")
    vq = simulation_voice_quality(sim)
    closes = sim.switch_times[~sim.switch_to_open]
    gci = vq.instants.gci_s + sim.t[0] + 0.5 * (sim.t[-1] - sim.t[0])
    assert len(gci) > 25
    err = np.array([np.min(np.abs(closes - x)) for x in gci])
    assert err.max() < 1e-4
    m = vq.median()
    assert 0.5 < m["OQ"] < 0.8 and 0 < m["NAQ"] < 0.1 and m["H1H2_db"] > 0
