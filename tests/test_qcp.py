"""Quasi-closed-phase analysis and exact integration (casvoice.analysis.qcp, iaif.integrate,
speech_iaif(method="qcp")): the weighted LPC against a known all-pole filter, the
integrators against their definitions, and the recovered flow against the flow that made a
model's own radiated pressure."""

import json

import numpy as np
import pytest
from scipy import signal
from scipy.io import wavfile
from test_gci import lf_vowel
from test_voice_quality import lf_truth

from casvoice.analysis.audio import _resample as resample
from casvoice.analysis.iaif import integrate, lpc
from casvoice.analysis.qcp import ame_weights, weighted_lpc
from casvoice.analysis.speech import speech_iaif
from casvoice.analysis.voice_quality import voice_quality
from casvoice.cli import main
from casvoice.errors import ParameterError

FS = 10000.0


def tract(fs=FS):
    """A(z) of three resonances (Hz, bandwidth Hz)."""
    a = np.array([1.0])
    for f, b in [(500.0, 80.0), (1500.0, 100.0), (2500.0, 150.0)]:
        r, th = np.exp(-np.pi * b / fs), 2 * np.pi * f / fs
        a = np.convolve(a, [1, -2 * r * np.cos(th), r * r])
    return a


def test_ame_weights_follow_their_definition():
    T, g = 100, [20, 120, 220]
    w = ame_weights(300, g, T, dq=0.7, pq=0.1, floor=1e-5, ramp=5)
    for k in g:
        inside = w[k + 10 + 5 : k + 80 - 5]
        assert np.all(inside == 1.0)
        assert np.all(np.diff(w[k + 10 : k + 16]) > 0)  # the rising ramp
        assert np.all(np.diff(w[k + 74 : k + 80]) < 0)  # the falling one
    assert np.all(w[:30] == 1e-5) and np.all(w[100:130] == 1e-5)  # around each closure
    assert np.all(ame_weights(50, [], T) == 1.0)
    with pytest.raises(ParameterError, match="DQ"):
        ame_weights(300, g, T, dq=0.95, pq=0.1)


def test_weighted_lpc_sees_the_tract_behind_its_excitation():
    """An all-pole tract driven only during an 'open phase' around each closure: wherever
    the excitation is zero the prediction error of the true A(z) is exactly zero, so WLP
    with those samples kept and the others weighted away returns A(z) (measured to 6e-9,
    the bias of its 1e-12 diagonal loading on ill-conditioned normal equations; asserted to
    1e-6), while plain LPC on the same frame is biased by the excitation (> 0.05)."""
    rng = np.random.default_rng(3)
    a = tract()
    T, n = 80, 400
    gci = np.arange(30, n, T)
    e = np.zeros(n)
    for k in gci:  # excitation in [k − 0.2 T, k + 0.1 T)
        e[k - 16 : k + 8] = rng.standard_normal(24)
    x = signal.lfilter([1.0], a, e)
    w = ame_weights(n, gci, T, floor=0.0, ramp=3)
    assert np.all(w[e != 0] == 0)
    np.testing.assert_allclose(weighted_lpc(x, w, len(a) - 1), a, atol=1e-6)
    assert np.max(np.abs(lpc(x, len(a) - 1) - a)) > 0.05


def test_exact_and_leaky_integration_against_their_definitions():
    """lip = 1: the cumulative sum, high-passed at zero phase, returns the flow whose exact
    differences it was given (high-passed the same way). lip = 0.99: across a closed phase
    (no input) the output relaxes geometrically, y_{n+1} = 0.99 y_n — the slope the leaky
    integrator gives a closed phase."""
    t = np.arange(int(0.5 * FS)) / FS
    phase = (t * 120.0) % 1.0
    u = np.where(phase < 0.6, np.sin(np.pi * phase / 0.6) ** 2, 0.0)  # closed for 0.4 T
    dg = np.diff(u, prepend=0.0)
    hp = signal.sosfiltfilt(signal.butter(2, 40.0, "high", fs=FS, output="sos"), u)
    np.testing.assert_allclose(integrate(dg, 1.0, FS, 40.0), hp, atol=1e-9)
    y = integrate(dg, 0.99, FS)
    closed = np.flatnonzero((phase > 0.65) & (phase < 0.95) & (t > 0.2))
    nxt = closed[1:][np.diff(closed) == 1]  # consecutive samples of one closed phase
    assert len(nxt) > 500
    np.testing.assert_allclose(y[nxt], 0.99 * y[nxt - 1], rtol=1e-12, atol=1e-15)
    assert np.array_equal(integrate(u, None, FS), u)
    with pytest.raises(ParameterError, match="high-pass"):
        integrate(dg, 1.0, FS, 0.0)
    with pytest.raises(ParameterError, match="lip"):
        integrate(dg, 1.2, FS)


@pytest.mark.parametrize("fs", [16000.0, 10000.0])
def test_the_flow_of_a_model_made_recording(model_vowel, fs):
    """The model's own radiated pressure, an exact derivative of the mouth flow: with QCP
    and exact integration the detector's OQ of the recovered flow is that of the flow that
    made it within 0.02 (measured +0.005 … +0.008); IAIF with the leaky integrator puts it
    above 0.8 (measured 0.82 … 0.99: the closed phase slopes). The polarity is found right
    at both rates (the old vote, on the raw derivative, failed at 10 kHz)."""
    x = resample(model_vowel["x"], 16000, int(fs)) if fs != 16000 else model_vowel["x"]
    qcp = speech_iaif(x, fs, method="qcp", lip=1.0)
    old = speech_iaif(x, fs, method="iaif", lip=0.99)
    assert not qcp.flipped and not old.flipped
    assert qcp.method == "qcp" and "quasi-closed-phase" in qcp.notes[-1]
    oq = voice_quality(qcp.flow, fs, qcp.voicing).median()["OQ"]
    assert oq == pytest.approx(model_vowel["oq"], abs=0.02)
    assert voice_quality(old.flow, fs, old.voicing).median()["OQ"] > 0.8


def test_qcp_on_a_100_hz_lf_vowel():
    """The acceptance of issue 10 §2 for IAIF, met by QCP too (the vowel's lip radiation is
    the analysis' 0.99): NAQ and OQ within 10 %, H1–H2 within 1.5 dB (measured OQ −2 %,
    NAQ +3 %, H1–H2 −0.25 dB; IAIF −1 %, −3 %, −0.5 dB)."""
    x, _, _ = lf_vowel(100.0, seed=0)
    res = speech_iaif(x, 16000.0, method="qcp")
    med, tr = voice_quality(res.flow, res.fs, res.voicing).median(), lf_truth()
    assert med["NAQ"] == pytest.approx(tr["NAQ"], rel=0.10)
    assert med["OQ"] == pytest.approx(tr["OQ"], rel=0.10)
    assert med["H1H2_db"] == pytest.approx(tr["H1H2_db"], abs=1.5)


def test_method_option_of_the_command(tmp_path, capsys):
    x, _, _ = lf_vowel(120.0, seed=1)
    path = tmp_path / "v.wav"
    wavfile.write(path, 16000, x.astype(np.float32))
    assert main(["iaif", str(path), "--method", "qcp", "--lip", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "qcp" and any("QCP" in n for n in out["notes"])
    assert out["f0_hz"] == pytest.approx(120.0, rel=0.01)
    assert main(["iaif", str(path), "--lip", "1.5"]) == 2
    assert "--lip must lie in (0, 1]" in capsys.readouterr().err
    assert main(["iaif", "--method", "qcp"]) == 2  # a coupled run has no recording
    assert "apply to a recording" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="method"):
        speech_iaif(x, 16000.0, method="cp")
