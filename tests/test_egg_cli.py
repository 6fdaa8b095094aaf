"""``casvoice iaif FILE --egg-channel K`` (and ``fit``): the electroglottograph read beside
the sound, found when it is not named, and the acoustic instants measured against it
(issue 17 §1, §7). The recordings are excerpts of Praat's own EGG test sounds
(tests/data/README.md): aaaa02 (channel 0 microphone, channel 1 EGG; /a/ at ~200 Hz) and
s_egg_test (channel 0 EGG, channel 1 speech; a male voice at ~130 Hz)."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.io import wavfile

from casvoice.analysis.egg import egg_analysis
from casvoice.cli import main

DATA = Path(__file__).parent / "data"
AAAA, MALE = DATA / "aaaa02_excerpt.wav", DATA / "s_egg_test_excerpt.wav"


def iaif(capsys, *argv):
    code = main(["iaif", *map(str, argv), "--json"])
    captured = capsys.readouterr()
    return code, (json.loads(captured.out) if code in (0, 3) else None), captured.err


@pytest.mark.parametrize("path,egg_ch,sound_ch", [(AAAA, 1, 0), (MALE, 0, 1)])
def test_the_egg_channel_is_found_and_never_averaged_in(capsys, path, egg_ch, sound_ch):
    code, out, _ = iaif(capsys, path)
    assert code == 0
    assert out["channel"] == sound_ch  # the sound alone, not the mean with the EGG
    egg = out["egg"]
    assert egg["source"] == {"channel": egg_ch} and "looks like an EGG" in egg["detected"]
    assert out["notes"][0].startswith(f"channel {egg_ch} looks like an EGG")
    # the block is the analysis of that channel (the module's own test checks the analysis
    # against constructed EGGs; here: the CLI reads the right samples over the right span)
    rate, x = wavfile.read(path)
    direct = egg_analysis(x[:, egg_ch].astype(float), rate)
    assert egg["cycles"] == len(direct)
    assert egg["oq"]["median"] == pytest.approx(float(np.median(direct.oq)), abs=1e-12)
    assert egg["gci_s"] == pytest.approx(direct.gci_s.tolist(), abs=1e-12)
    # the EGG's F0 and the sound's agree (independent estimators: dEGG closures, YIN)
    assert egg["f0_hz"] == pytest.approx(out["f0_hz"], rel=0.02)
    # the sound reaches the microphone after the folds close, by the tract and the air
    # between the mouth and the microphone: a fraction of a millisecond to ~1.5 ms
    assert 0.2e-3 < egg["delay_s"] < 2e-3
    cmp = egg["acoustic_vs_egg"]
    assert cmp["matched_share"] > 0.6
    assert abs(cmp["gci_error_ms"]["median"]) < 0.2  # the closures agree once delayed


def test_named_channels_win_over_detection_and_the_opening_bias_is_said(capsys):
    code, named, _ = iaif(capsys, AAAA, "--channel", "0", "--egg-channel", "1")
    assert code == 0 and named["egg"]["detected"] is None
    code, found, _ = iaif(capsys, AAAA)
    assert named["egg"]["oq"] == found["egg"]["oq"] and named["f0_hz"] == found["f0_hz"]
    # the acoustic openings come early against the EGG's (measured +0.30 in OQ with IAIF):
    # nothing stays silent about it
    err = named["egg"]["acoustic_vs_egg"]["oq_error"]["median"]
    assert err > 0.1 and any("not reliable" in n for n in named["notes"])
    # --channel alone: no detection, the named channel
    code, alone, _ = iaif(capsys, AAAA, "--channel", "0")
    assert code == 0 and alone["egg"] is None and alone["channel"] == 0


def test_an_egg_in_a_separate_file(capsys, tmp_path):
    rate, x = wavfile.read(AAAA)
    mic, egg = tmp_path / "mic.wav", tmp_path / "egg.wav"
    wavfile.write(mic, rate, x[:, 0])
    wavfile.write(egg, rate, x[:, 1])
    code, out, _ = iaif(capsys, mic, "--egg", egg, "--start", "0.1", "--end", "0.5")
    code2, ref, _ = iaif(capsys, AAAA, "--egg-channel", "1", "--start", "0.1", "--end", "0.5")
    assert code == code2 == 0
    assert out["egg"]["source"] == {"file": str(egg)}
    assert out["egg"]["gci_s"] == ref["egg"]["gci_s"] and out["egg"]["gci_s"][0] >= 0.1
    before = egg.read_bytes()
    code = main(["iaif", str(mic), "--egg", str(egg), "--flow-wav", str(egg)])
    assert code == 2 and egg.read_bytes() == before  # an input is never an output


@pytest.mark.parametrize("argv,msg", [
    (["--egg-channel", "0"], "looks like speech"),  # the microphone named as the EGG
    (["--channel", "1", "--egg-channel", "1"], "both name channel 1"),
    (["--egg-channel", "2"], "out of range"),
    (["--egg-channel", "1", "--egg", "x.wav"], "give one"),
    (["--egg-channel", "1", "--egg-criterion", "bogus"], "criterion"),
])
def test_bad_egg_options_are_refused_by_name(capsys, tmp_path, argv, msg):
    code, _, err = iaif(capsys, AAAA, *argv, "--plot", tmp_path / "f.png")
    assert code == 2 and msg in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_flat_egg_channel_is_refused(capsys, tmp_path):
    rate, x = wavfile.read(AAAA)
    flat = x.copy()
    flat[:, 1] = 0
    path = tmp_path / "flat.wav"
    wavfile.write(path, rate, flat)
    code, _, err = iaif(capsys, path, "--egg-channel", "1")
    assert code == 2 and "EGG" in err and "channel 1" in err


@pytest.mark.slow
def test_the_fit_is_checked_against_the_egg(capsys):
    """The fit's own check measures the model with the detector that aimed it (like with
    like); the EGG is independent. On aaaa02 the fitted glottis is open ~0.89 of each
    period while the folds touch 36 % of it (EGG OQ 0.64): the fit says so and exits 3."""
    code = main(["fit", str(AAAA), "--start", "0.05", "--end", "0.55", "--json"])
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["channel"] == 0 and out["egg"]["source"] == {"channel": 1}
    versus = out["model_vs_egg"]
    assert versus["egg_oq"] == pytest.approx(0.645, abs=0.03)
    assert versus["oq_event"] == out["model"]["oq_event"]
    assert versus["oq_error"] == pytest.approx(versus["oq_event"] - versus["egg_oq"])
    assert versus["passed"] == (abs(versus["oq_error"]) <= versus["tolerance"])
    if not versus["passed"]:
        assert code == 3 and "does not reproduce the folds' contact" in captured.err
        assert out["verdict"].startswith("NOT reproduced") and "EGG" in out["verdict"]


def _crossings(t, y, rising: bool):
    """Times where y crosses 0 (upward or downward), linearly interpolated."""
    a, b = y[:-1], y[1:]
    i = np.flatnonzero((a < 0) & (b >= 0) if rising else (a >= 0) & (b < 0))
    return t[i] + (t[i + 1] - t[i]) * (0 - a[i]) / (b[i] - a[i])


def test_the_model_made_egg_closes_where_the_folds_touch():
    """The contact depth max(0, −ΔW1) read as an EGG: DECOM's closures (the fastest gain of
    contact) follow the instants the folds touch (ΔW1 falling through 0, found here by
    interpolating the state) by one fixed lag, measured 157 µs (the penetration's growth
    peaks after the touch, and the 0.08 ms smoothing), the same in every cycle to within a
    microsecond; its F0 is the model's. Its openings (the fastest loss of contact, DECOM's
    definition) come before the folds part (ΔW1 rising through 0), so the EGG's OQ exceeds
    the share of the period with ΔW1 > 0 (measured 0.673 against 0.612)."""
    import casvoice as cv

    sim = cv.simulate("glottis", duration=0.6, scheme="accurate")
    keep = sim.t >= 0.3
    t, dw1 = sim.t[keep], sim.dW1[keep]
    egg = egg_analysis(sim.contact_depth[keep], 1.0 / sim.dt)
    touch, part = _crossings(t, dw1, rising=False), _crossings(t, dw1, rising=True)
    gci = t[0] + egg.gci_s
    nearest = touch[np.argmin(np.abs(touch[None, :] - gci[:, None]), axis=1)]
    lag = gci - nearest
    assert len(egg) >= 30 and np.all((lag > 0) & (lag < 0.25e-3)), lag
    assert np.ptp(lag) < 5e-6
    m = cv.pulse_metrics(sim)
    assert egg.f0_hz == pytest.approx(m.f0_hz, rel=1e-3)
    goi = t[0] + egg.goi_s
    after = part[np.searchsorted(part, goi)]
    assert np.all(goi < after) and np.all(goi > nearest)
    assert np.median(egg.oq) > m.open_quotient


def test_a_model_made_recording_with_its_egg(capsys, tmp_path):
    """``simulate --wav F --wav-contact`` writes the mouth pressure and the contact depth
    as two channels; ``iaif F`` finds the EGG channel by itself (as on the real recordings)
    and its F0 is the model's."""
    wav = tmp_path / "voice.wav"
    assert main(["simulate", "--preset", "feedback", "--duration", "0.6", "--scheme",
                 "accurate", "--wav", str(wav), "--wav-contact", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    rate, x = wavfile.read(wav)
    assert rate == 44100 and x.shape[1] == 2
    code, out, _ = iaif(capsys, wav, "--start", "0.3")
    assert code == 0 and out["channel"] == 0 and out["egg"]["source"] == {"channel": 1}
    assert out["egg"]["f0_hz"] == pytest.approx(sim["f0_hz"], rel=5e-3)
    code = main(["simulate", "--preset", "feedback", "--wav-contact"])
    assert code == 2 and "--wav" in capsys.readouterr().err
