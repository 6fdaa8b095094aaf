"""Reading recordings (issue 10 §1): sample types, channels, spans, resampling, and the
clear errors (exit 2, nothing written, the cause named) of ``casvoice iaif FILE.wav``."""

import re

import numpy as np
import pytest
from scipy.io import wavfile

from casvoice.analysis.audio import CLIP_LIMIT, read_audio
from casvoice.cli import main
from casvoice.errors import DataFileError, ParameterError


def tone(rate, dur=0.5, f=150.0, amp=0.5):
    t = np.arange(int(dur * rate)) / rate
    return amp * np.sin(2 * np.pi * f * t)


def write(path, rate, x, dtype):
    if dtype == np.int16:
        data = np.round(x * 32767).astype(np.int16)
    elif dtype == np.int32:
        data = np.round(x * (2**31 - 1)).astype(np.int32)
    elif dtype == np.uint8:
        data = np.round(128 + x * 127).astype(np.uint8)
    else:
        data = x.astype(dtype)
    wavfile.write(path, rate, data)
    return path


@pytest.mark.parametrize("dtype", [np.int16, np.int32, np.uint8, np.float32, np.float64])
@pytest.mark.parametrize("rate", [16000, 44100])
def test_sample_types_and_rates(tmp_path, dtype, rate):
    x = tone(rate)
    a = read_audio(write(tmp_path / "a.wav", rate, x, dtype))
    assert a.rate == rate and a.channel == 0 and a.samples.dtype == np.float64
    assert abs(a.duration - 0.5) < 1e-3 and a.clipped_share == 0 and a.notes == []
    tol = 1e-2 if dtype == np.uint8 else 1e-4
    np.testing.assert_allclose(a.samples, x, atol=tol)


def test_channels_span_and_resampling(tmp_path):
    rate = 44100
    x = tone(rate, dur=1.0)
    path = write(tmp_path / "s.wav", rate, np.stack([x, -0.5 * x], axis=1), np.float32)
    mean = read_audio(path)
    assert mean.channel == "mean" and "mean of the 2 channels" in mean.notes[0]
    np.testing.assert_allclose(mean.samples, 0.25 * x, atol=1e-6)
    right = read_audio(path, channel=1, start=0.2, end=0.7, rate=10000)
    assert right.channel == 1 and right.rate == 10000 and right.start == pytest.approx(0.2)
    assert len(right.samples) == 5000 and "resampled from 44100 Hz" in right.notes[-1]
    ref = -0.5 * tone(10000, dur=1.0)[2000:7000]
    np.testing.assert_allclose(right.samples[100:-100], ref[100:-100], atol=2e-3)
    with pytest.raises(ParameterError, match="channel 2 out of range.*2 channels"):
        read_audio(path, channel=2)
    with pytest.raises(ParameterError, match="start 1.5 s is outside"):
        read_audio(path, start=1.5)
    with pytest.raises(ParameterError, match="end 2 s is outside"):
        read_audio(path, end=2.0)
    with pytest.raises(ParameterError, match="after start"):
        read_audio(path, start=0.5, end=0.3)


def test_unnormalised_float_and_some_clipping(tmp_path):
    x = tone(16000, amp=3.0)
    a = read_audio(write(tmp_path / "f.wav", 16000, x, np.float32))
    assert np.max(np.abs(a.samples)) == pytest.approx(1.0) and "divided by their peak" in a.notes[0]
    y = np.clip(tone(16000, amp=1.002), -1, 1)  # a few per cent of the samples at full scale
    b = read_audio(write(tmp_path / "c.wav", 16000, y, np.int16))
    assert 0.01 < b.clipped_share < CLIP_LIMIT and "clipped" in b.notes[-1]


def _cases(tmp_path):
    rate = 16000
    cases = {}
    cases["empty"] = (write(tmp_path / "empty.wav", rate, np.zeros(0), np.int16), [], "empty")
    cases["short"] = (
        write(tmp_path / "short.wav", rate, tone(rate, 0.05), np.int16),
        [],
        "too short",
    )
    cases["silent"] = (write(tmp_path / "silent.wav", rate, np.zeros(rate), np.int16), [], "silent")
    clipped = np.clip(tone(rate, amp=4.0), -1, 1)
    cases["clipped"] = (
        write(tmp_path / "clip.wav", rate, clipped, np.int16),
        [],
        r"mostly clipped: 8\d\.\d % of the samples",
    )
    noise = 0.3 * np.random.default_rng(1).standard_normal(rate)
    cases["unvoiced"] = (
        write(tmp_path / "noise.wav", rate, noise, np.float32),
        [],
        "no voiced frames",
    )
    stereo = write(tmp_path / "st.wav", rate, np.stack([tone(rate)] * 2, axis=1), np.int16)
    cases["channel"] = (stereo, ["--channel", "3"], "channel 3 out of range")
    cases["span"] = (stereo, ["--start", "0.6"], "start 0.6 s is outside")
    text = tmp_path / "notes.wav"
    text.write_text("this is not audio\n" * 20)
    cases["text"] = (text, [], "not a readable WAV")
    cases["missing"] = (tmp_path / "none.wav", [], "no such file")
    return cases


@pytest.mark.parametrize(
    "case",
    ["empty", "short", "silent", "clipped", "unvoiced", "channel", "span", "text", "missing"],
)
def test_bad_recordings_exit_2_and_write_nothing(tmp_path, capsys, case):
    path, extra, message = _cases(tmp_path)[case]
    out = tmp_path / "out"
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [
        "iaif",
        str(path),
        *extra,
        "--json",
        "--out",
        str(out / "flow.npz"),
        "--flow-wav",
        str(out / "flow.wav"),
        "--plot",
        str(out / "f.png"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr()
    assert err.out == "" and "casvoice iaif: error:" in err.err
    assert re.search(message, err.err), err.err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no output, no folder


def test_errors_of_the_reader_are_typed(tmp_path):
    cases = _cases(tmp_path)
    for name in ("empty", "short", "silent", "clipped", "text", "missing"):
        with pytest.raises(DataFileError):
            read_audio(cases[name][0])
