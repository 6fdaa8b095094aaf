"""``casvoice iaif FILE.wav`` and ``casvoice.analysis.speech`` (issue 10 §2): voicing, F0 and
frame-wise IAIF of synthetic vowels of known source and tract, the JSON contract and the
output files, the polarity check, and a real-speech excerpt (CMU ARCTIC, tests/data)."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import signal
from scipy.io import wavfile

from casvoice.analysis.audio import _resample as resample
from casvoice.analysis.audio import read_audio
from casvoice.analysis.pulses import LFPulse
from casvoice.analysis.speech import speech_iaif, voicing
from casvoice.cli import main

FORMANTS = [(500.0, 60.0), (1500.0, 90.0), (2500.0, 120.0), (3500.0, 160.0)]
DATA = Path(__file__).parent / "data"


def all_pole(formants, fs):  # as in tests/test_iaif.py
    a = np.array([1.0])
    for f, b in formants:
        r, th = np.exp(-np.pi * b / fs), 2 * np.pi * f / fs
        a = np.convolve(a, [1, -2 * r * np.cos(th), r * r])
    return a


def vowel(f0, fs, dur=0.6, jitter=0.01, snr_db=30.0, seed=0):
    """LF pulses (tp, te, ta = 0.45, 0.6, 0.02 of each period) whose periods vary by
    ``jitter`` (relative standard deviation), through the four known resonances and a lip
    radiation (1 − 0.99 z⁻¹), plus white noise at ``snr_db``; peak 0.5."""
    rng = np.random.default_rng(seed)
    parts, n = [], 0
    while n < dur * fs:
        T = (1 + jitter * rng.standard_normal()) / f0
        m = int(round(T * fs))
        lf = LFPulse(0.45 * T, 0.6 * T, 0.02 * T, T)
        parts.append(lf.flow(np.arange(m) * T / m))
        n += m
    U = np.concatenate(parts)
    p = signal.lfilter([1, -0.99], [1.0], signal.lfilter([1.0], all_pole(FORMANTS, fs), U))
    p += rng.standard_normal(len(p)) * np.sqrt(np.mean(p**2) / 10 ** (snr_db / 10))
    return 0.5 * p / np.max(np.abs(p))


@pytest.mark.parametrize("f0", [100.0, 200.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_synthetic_vowels_f0_and_formants(f0, seed):
    """30 dB SNR, 1 % jitter, made at 16 kHz and analysed at 10 kHz: F0 within 1 %
    (measured within 0.2 %), F1–F3 within 5 % (measured ≤ 4 %: F1 of the 200 Hz vowel is
    pulled towards its harmonics), F4 within 10 % (the noise floor at 3.5 kHz; ≤ 9 %)."""
    audio = resample(vowel(f0, 16000.0, seed=seed), 16000, 10000)
    res = speech_iaif(audio, 10000.0)
    assert res.voiced_frames == len(res.voicing.t_s)
    assert res.f0_hz == pytest.approx(f0, rel=0.01)
    assert not res.flipped and res.notes == []
    ref = np.array([f for f, _ in FORMANTS])
    assert len(res.formants_hz) == 4
    np.testing.assert_allclose(res.formants_hz[:3], ref[:3], rtol=0.05)
    np.testing.assert_allclose(res.formants_hz[3], ref[3], rtol=0.10)
    assert np.all(res.bandwidths_hz > 0)


def test_inverted_recording_is_flipped():
    x = resample(vowel(120.0, 16000.0), 16000, 10000)
    up, down = speech_iaif(x, 10000.0), speech_iaif(-x, 10000.0)
    assert not up.flipped and down.flipped and "polarity inverted" in down.notes[0]
    np.testing.assert_allclose(down.flow, up.flow, atol=1e-9)
    np.testing.assert_allclose(down.formants_hz, up.formants_hz)


def test_voicing_of_silence_then_vowel():
    fs = 10000.0
    x = np.concatenate(
        [
            1e-4 * np.random.default_rng(2).standard_normal(3000),
            resample(vowel(150.0, 16000.0, dur=0.4), 16000, 10000),
        ]
    )
    vc = voicing(x, fs)
    assert not vc.voiced[vc.t_s < 0.28].any() and vc.voiced[vc.t_s > 0.33].all()
    assert vc.f0_median_hz == pytest.approx(150.0, rel=0.01)


def test_command_on_a_stereo_file(tmp_path, capsys):
    """A 44.1 kHz float32 stereo file (the vowel on channel 1, noise on channel 0): the JSON
    contract, the span, and the three output files."""
    rate = 44100
    v = vowel(100.0, rate, dur=0.8)
    noise = 0.05 * np.random.default_rng(3).standard_normal(len(v))
    wav = tmp_path / "st.wav"
    wavfile.write(wav, rate, np.stack([noise, v], axis=1).astype(np.float32))
    npz, fw, png = tmp_path / "o" / "flow.npz", tmp_path / "o" / "flow.wav", tmp_path / "f.png"
    argv = [
        "iaif",
        str(wav),
        "--channel",
        "1",
        "--start",
        "0.1",
        "--end",
        "0.7",
        "--json",
        "--out",
        str(npz),
        "--flow-wav",
        str(fw),
        "--plot",
        str(png),
        "--lip",
        "0.99",
    ]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "f0_hz",
        "formants_hz",
        "bandwidths_hz",
        "frames",
        "notes",
        "channel",
        "voiced_frames",
    ):
        assert key in out
    assert out["channel"] == 1 and out["start_s"] == pytest.approx(0.1)
    assert out["end_s"] == pytest.approx(0.7, abs=1e-3)
    assert out["f0_hz"] == pytest.approx(100.0, rel=0.01)
    np.testing.assert_allclose(out["formants_hz"][:3], [500, 1500, 2500], rtol=0.05)
    assert out["voiced_frames"] == sum(f["voiced"] for f in out["frames"]) > 40
    assert out["frames"][0]["t_s"] == pytest.approx(0.12)
    assert any("resampled" in n for n in out["notes"])
    with np.load(npz) as z:
        assert set(z.files) == {"t", "signal", "flow", "flow_derivative", "fs"}
        assert len(z["flow"]) == len(z["t"]) == 6000 and float(z["fs"]) == 10000.0
    r, y = wavfile.read(fw)
    assert r == 10000 and y.dtype == np.int16 and len(y) > 5000
    assert png.stat().st_size > 10_000


def test_model_mode_refuses_recording_options(capsys):
    assert main(["iaif", "--channel", "1", "--duration", "0.2"]) == 2
    assert "--channel apply to a recording" in capsys.readouterr().err


def test_real_speech_excerpt(capsys):
    """1 s of CMU ARCTIC a0007 (male speaker bdl, tests/data/README.md): voiced frames
    found, the median F0 of a male voice (measured 135 Hz), formants in speech's range."""
    path = DATA / "arctic_a0007_excerpt.wav"
    assert main(["iaif", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["voiced_frames"] >= 30
    assert 70 <= out["f0_hz"] <= 200
    assert 200 <= out["formants_hz"][0] <= 1000 and len(out["formants_hz"]) >= 3
    assert np.all(np.diff(out["formants_hz"]) > 0)
    assert not out["polarity_flipped"]
    assert read_audio(path).rate == 16000


def test_real_speech_f0_agrees_with_an_independent_tracker():
    """F0 of the ARCTIC excerpt against SWIPE (pysptk, run once offline; its output and the
    command are stored beside the excerpt): the medians within 2 %, and at least 80 % of the
    frames both call voiced within 2 %."""
    import json
    from pathlib import Path

    from casvoice.analysis.audio import read_audio
    from casvoice.analysis.speech import voicing

    data = Path(__file__).parent / "data"
    ref = json.loads((data / "arctic_a0007_excerpt.swipe.json").read_text())
    f0_ref = np.array(ref["f0_hz"])
    a = read_audio(data / "arctic_a0007_excerpt.wav")
    vo = voicing(a.samples, a.rate)
    assert abs(vo.f0_median_hz / np.median(f0_ref[f0_ref > 0]) - 1) < 0.02
    t = np.arange(len(f0_ref)) * ref["hop_s"]
    ours = np.interp(t, vo.t_s, np.where(vo.voiced, vo.f0_hz, np.nan))
    both = (f0_ref > 0) & np.isfinite(ours)
    assert both.sum() > 40
    assert np.mean(np.abs(ours[both] / f0_ref[both] - 1) < 0.02) >= 0.8
