"""Recordings as inputs of ``casvoice iaif FILE.wav`` and ``casvoice fit FILE.wav``: no
command writes onto one of its inputs or through a symbolic link; damaged files are refused
by name or read as Praat and sox read them; every numeric option is bounded (NaN and inf
included) by one validation both commands share; nothing above the file's own band is
reported; a pure tone is not a voice; a fit that did not succeed exits 3."""

import hashlib
import json
import os
import struct
import time

import numpy as np
import pytest
from scipy import signal
from scipy.io import wavfile
from test_cli_outputs import no_simulation, run  # noqa: F401 (a fixture)
from test_gci import lf_train
from test_iaif_files import DATA, vowel

from casvoice.analysis.audio import read_audio, wav_header
from casvoice.analysis.gci import glottal_instants
from casvoice.analysis.speech import TONE_CONTRAST_DB, harmonic_contrast_db, voicing
from casvoice.cli._common import check_output_path
from casvoice.errors import DataFileError, ParameterError

COMMANDS = ("iaif", "fit")


def pcm16(path, rate, x):
    """``x`` (peak ≤ 1) as a 16-bit PCM WAV at ``rate``; returns the int16 samples."""
    data = np.round(np.asarray(x) * 32767).astype(np.int16)
    wavfile.write(path, rate, data)
    return data


@pytest.fixture
def voice(tmp_path):
    """0.5 s of a 120 Hz synthetic vowel (tests/test_iaif_files.py) at 16 kHz, 16-bit."""
    path = tmp_path / "voice.wav"
    pcm16(path, 16000, vowel(120.0, 16000.0, dur=0.5))
    return path


def digest(folder):
    """{relative path: (is a link, content's sha256 or the link's target)} of ``folder``."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_symlink():
            out[str(p.relative_to(folder))] = ("link", os.readlink(p))
        elif p.is_file():
            out[str(p.relative_to(folder))] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def header_fields(path):
    """Byte offsets of the canonical 44-byte header scipy writes: RIFF size 4, channels 22,
    rate 24, block align 32, data size 40."""
    b = path.read_bytes()
    assert b[36:40] == b"data" and b[12:16] == b"fmt "
    return bytearray(b)


# --- 2. no command writes onto its input, nor through a symbolic link --------------------


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("how", ["same", "relative", "hard link", "input is a link"])
def test_no_output_onto_the_input(command, how, tmp_path, capsys, monkeypatch):
    """The recording named as an output — by the same name, another spelling, a hard link,
    or the input given through a symbolic link — is refused before any work: exit 2, every
    file as it was. The input is named .png for fit, whose only output is a figure."""
    monkeypatch.chdir(tmp_path)
    sub = tmp_path / "sub"
    sub.mkdir()
    rec = sub / ("take.wav" if command == "iaif" else "take.png")
    pcm16(rec, 16000, vowel(120.0, 16000.0, dur=0.3))
    given, target = rec, rec
    if how == "relative":
        target = os.path.join("sub", "..", "sub", rec.name)
    elif how == "hard link":
        target = sub / ("copy" + rec.suffix)
        os.link(rec, target)
    elif how == "input is a link":
        given = tmp_path / ("link" + rec.suffix)
        given.symlink_to(rec)
    option = "--flow-wav" if command == "iaif" else "--plot"
    before = digest(tmp_path)
    code, out, err = run(capsys, command, given, option, target)
    assert code == 2, err
    assert f"{option} {target} is the input FILE.wav {given}" in err and "Traceback" not in err
    assert out == "" and digest(tmp_path) == before


def test_an_input_protected_after_the_outputs_were_added(tmp_path):
    from casvoice.cli._common import Outputs

    rec = tmp_path / "r.wav"
    rec.write_bytes(b"RIFF")
    outputs = Outputs()
    outputs.add(rec, "--flow-wav", (".wav",))
    with pytest.raises(ParameterError, match="--flow-wav .* is the input FILE.wav"):
        outputs.protect(rec, "FILE.wav")


@pytest.mark.parametrize("target", ["missing", "existing"])
def test_an_output_that_is_a_symbolic_link_is_refused(target, tmp_path, capsys, voice):
    """A link planted where an output goes (to a file elsewhere, existing or not) is
    refused, and neither the link nor what it points to changes."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    aim = elsewhere / "precious.wav"
    if target == "existing":
        aim.write_bytes(b"keep me")
    link = tmp_path / "flow.wav"
    link.symlink_to(aim)
    before = digest(tmp_path)
    code, _, err = run(capsys, "iaif", voice, "--flow-wav", link)
    assert code == 2 and "is a symbolic link" in err and "redirect the write" in err
    assert digest(tmp_path) == before


def test_every_command_refuses_a_symlinked_output(tmp_path, capsys, no_simulation):  # noqa: F811
    link = tmp_path / "run.npz"
    link.symlink_to(tmp_path / "nowhere.npz")
    code, _, err = run(capsys, "simulate", "--duration", "0.05", "--out", link)
    assert code == 2 and "symbolic link" in err


def test_check_output_path_keeps_its_three_positional_arguments(tmp_path):
    """Another command calls it with (path, option, suffixes): an existing file may be named
    (a sweep file is continued), a link may not."""
    f = tmp_path / "s.jsonl"
    f.write_text("{}\n")
    assert check_output_path(f, "--out", (".jsonl",)) == f
    link = tmp_path / "l.jsonl"
    link.symlink_to(f)
    with pytest.raises(ParameterError, match="--out .*l.jsonl is a symbolic link"):
        check_output_path(link, "--out", (".jsonl",))
    with pytest.raises(ParameterError, match="is the input FILE.wav"):
        check_output_path(f, "--out", (".jsonl",), inputs=[(f, "FILE.wav")])


# --- 3. damaged headers: refused by name, or read as Praat and sox read them ---------------


def _damaged(tmp_path, kind):
    path = tmp_path / f"{kind.replace(' ', '_')}.wav"
    pcm16(path, 16000, vowel(120.0, 16000.0, dur=0.3))
    b = header_fields(path)
    if kind == "30-byte header":
        b = b[:30]
    elif kind == "0 channels":
        b[22:24] = struct.pack("<H", 0)
    elif kind == "0 Hz":
        b[24:28] = struct.pack("<I", 0)
    elif kind == "0 block align":
        b[32:34] = struct.pack("<H", 0)
    elif kind == "no data chunk":
        b = b[:36]
    path.write_bytes(bytes(b))
    return path


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(
    "kind, message",
    [
        ("30-byte header", "fmt chunk at byte 12 is cut short"),
        ("0 channels", "declares 0 channels"),
        ("0 Hz", "sample rate of 0 Hz"),
        ("0 block align", "0 bytes per sample frame"),
        ("no data chunk", "before the data chunk"),
    ],
)
def test_damaged_headers_are_refused_by_name(command, kind, message, tmp_path, capsys):
    """These raised struct.error, ZeroDivisionError, … from SciPy's reader (a traceback)."""
    path = _damaged(tmp_path, kind)
    code, out, err = run(capsys, command, path)
    assert code == 2 and out == ""
    assert err.startswith(f"casvoice {command}: error: {path} is not a readable WAV")
    assert message in err and "Traceback" not in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("command", COMMANDS)
def test_a_pipe_is_refused_not_waited_on(command, tmp_path, capsys):
    """A FIFO named as the recording blocked the read forever."""
    pipe = tmp_path / "pipe.wav"
    os.mkfifo(pipe)
    code, _, err = run(capsys, command, pipe)
    assert code == 2 and "is not a regular file" in err


def test_streaming_placeholder_sizes_are_read_to_the_end(tmp_path, capsys):
    """A valid PCM WAV whose RIFF size field is 8 and data size 0xFFFFFFD4, as Praat's
    cl_F1_2b_egg.wav (a streaming recorder's placeholders): the samples read back are the
    ones written, and a note says the sizes were placeholders — in the reader and in the
    command's JSON (SciPy alone raised UnboundLocalError)."""
    path = tmp_path / "stream.wav"
    written = pcm16(path, 16000, vowel(120.0, 16000.0, dur=0.4))
    b = header_fields(path)
    b[4:8] = struct.pack("<I", 8)
    b[40:44] = struct.pack("<I", 0xFFFFFFD4)
    path.write_bytes(bytes(b))
    a = read_audio(path)
    np.testing.assert_array_equal(np.round(a.samples * 32768).astype(np.int16), written)
    assert len(a.notes) == 1 and "placeholders" in a.notes[0] and "0xffffffd4" in a.notes[0]
    code, out, err = run(capsys, "iaif", path, "--json")
    assert code == 0 and err == ""
    res = json.loads(out)
    assert any("placeholders" in n for n in res["notes"])
    assert res["end_s"] == pytest.approx(len(written) / 16000, abs=1e-4)


def test_a_data_chunk_cut_in_half_is_one_note(tmp_path, capsys):
    """9. The file ends halfway through its data chunk: the whole samples present are read,
    the JSON says so in its notes, and nothing else reaches stderr (SciPy's WavFileWarning
    and its source line did); in text mode the note is one line."""
    path = tmp_path / "cut.wav"
    written = pcm16(path, 16000, vowel(120.0, 16000.0, dur=0.6))
    b = path.read_bytes()
    keep = 44 + (len(b) - 44) // 2 + 1  # odd: a sample cut in two as well
    path.write_bytes(b[:keep])
    h = wav_header(path)
    assert h.data_bytes == (keep - 44) // 2 * 2 and h.declared_bytes == len(b) - 44
    a = read_audio(path)
    np.testing.assert_array_equal(
        np.round(a.samples * 32768).astype(np.int16), written[: (keep - 44) // 2]
    )
    code, out, err = run(capsys, "iaif", path, "--json")
    assert code == 0 and err == ""
    cut = [n for n in json.loads(out)["notes"] if "cut short" in n]
    assert len(cut) == 1 and "50 %" in cut[0]
    code, out, err = run(capsys, "iaif", path)
    assert code == 0 and err == ""
    assert len([line for line in out.splitlines() if "note: the file is cut short" in line]) == 1


# --- 4, 5, 11. one validation of the shared options, before any work ---------------------


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("--start", "nan", "--start must be a finite number of s"),
        ("--end", "nan", "--end must be a finite number of s"),
        ("--end", "inf", "--end must be a finite number of s"),
        ("--start", "-0.1", "--start must be at least 0 s, got -0.1"),
        ("--fs", "inf", "--fs must be a finite number of Hz"),
        ("--fs", "nan", "--fs must be a finite number of Hz"),
        ("--fs", "1e7", "--fs must lie in 4000 … 192000 Hz, got 1e+07"),
        ("--fs", "1e9", "--fs must lie in 4000 … 192000 Hz, got 1e+09"),
        ("--fs", "3000", "--fs must lie in 4000 … 192000 Hz, got 3000"),
        ("--order", "0", "--order must lie in 1 … 60, got 0"),
        ("--glottis-order", "61", "--glottis-order must lie in 1 … 60, got 61"),
        ("--lip", "nan", "--lip must be a finite number"),
        ("--lip", "0", "--lip must lie in (0, 1], got 0"),
        ("--fmin", "inf", "--fmin must be a finite number of Hz"),
        ("--fmin", "30", "--fmin must be at least 40 Hz, got 30"),
        ("--fmax", "nan", "--fmax must be a finite number of Hz"),
        ("--fmax", "2500", "--fmax must be at most 2000 Hz"),
        ("--channel", "-1", "--channel must lie in 0 … 65534, got -1"),
    ],
)
def test_the_shared_options_are_checked_alike(option, value, message, tmp_path, capsys, voice):
    """iaif FILE and fit FILE give the same refusal for the same bad value (fit --order 0
    was silently the default), before anything is read or written."""
    png = tmp_path / "f.png"
    errors = []
    for command in COMMANDS:
        t = time.perf_counter()
        code, out, err = run(capsys, command, voice, f"{option}={value}", "--plot", png)
        assert code == 2 and out == "" and message in err, err
        assert time.perf_counter() - t < 5  # refused, not run (1e9 Hz ran for minutes)
        errors.append(err.split(": error: ", 1)[1])
    assert errors[0] == errors[1] and not png.exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_the_analysis_rate_is_bounded_by_the_files_own(command, tmp_path, capsys, voice):
    """At most twice the file's rate (or 20 kHz): 32 kHz for a 16 kHz file."""
    code, _, err = run(capsys, command, voice, "--fs", "40000")
    assert code == 2 and "--fs 40000 Hz is above 32000 Hz, the limit for" in err


@pytest.mark.parametrize(
    "option, value",
    [
        ("--spectrum", "nan"),
        ("--spectrum", "inf"),
        ("--spectrum-max-hz", "inf"),
        ("--spectrum-max-hz", "50"),
        ("--prior-factor", "nan"),
        ("--prior-factor", "1"),
        ("--dt", "inf"),
        ("--dt", "1e-9"),
        ("--p-sub", "nan"),
        ("--p-sub", "1e6"),
        ("--mean-flow", "inf"),
        ("--mean-flow", "0"),
        ("--cycles", "101"),
    ],
)
def test_the_fits_own_numeric_options_are_bounded(option, value, capsys, voice):
    code, _, err = run(capsys, "fit", voice, f"{option}={value}")
    assert code == 2 and f"casvoice fit: error: {option} must" in err, err


@pytest.mark.parametrize("value", ["nan", "inf", "0.05", "11"])
def test_the_duration_of_a_coupled_run_is_bounded(value, capsys, no_simulation):  # noqa: F811
    code, _, err = run(capsys, "iaif", f"--duration={value}")
    assert code == 2 and "--duration" in err and "must lie in (0.1, 10] s" in err


def test_recording_options_without_a_recording_are_refused(capsys):
    code, _, err = run(capsys, "iaif", "--fmin", "70", "--glottis-order", "4")
    assert code == 2 and "--glottis-order, --fmin apply to a recording" in err


# --- 8. nothing above the file's own band -----------------------------------------------


def test_a_2_khz_recording_reports_nothing_above_1_khz(tmp_path, capsys):
    """The vowel (F1 500 Hz) recorded at 2 kHz and analysed at the default 10 kHz: every
    formant reported lies below the file's 1 kHz band, F1 among them (within 5 %), and a
    note says what was dropped above it (the all-pole fit's spare poles: before, "formants"
    at 2258 Hz and more were reported)."""
    x = signal.resample_poly(vowel(120.0, 16000.0, dur=0.6), 1, 8)
    path = tmp_path / "lo.wav"
    pcm16(path, 2000, 0.5 * x / np.max(np.abs(x)))
    code, out, err = run(capsys, "iaif", path, "--json")
    assert code == 0, err
    res = json.loads(out)
    assert res["fs_hz"] == 10000 and 0 < len(res["formants_hz"]) == len(res["bandwidths_hz"])
    assert max(res["formants_hz"]) < 1000
    assert min(abs(f / 500 - 1) for f in res["formants_hz"]) < 0.05
    dropped = [n for n in res["notes"] if "nothing above 1000 Hz" in n]
    assert len(dropped) == 1 and "were dropped" in dropped[0]


def test_the_fits_spectrum_term_stays_in_the_files_band(tmp_path, capsys, monkeypatch):
    """--spectrum-max-hz above a 2 kHz file's 1 kHz band: the fit is given 1 kHz, and a
    note says so (the fit itself is stopped where it would start)."""
    import casvoice.inverse.recording_fit as rf

    seen = {}

    def stop(audio, params, free, **kw):
        seen.update(weights=kw["weights"], band=kw["iaif_options"]["band_hz"], notes=audio.notes)
        raise DataFileError("stopped before the fit")

    monkeypatch.setattr(rf, "fit_recording", stop)
    x = signal.resample_poly(vowel(120.0, 16000.0, dur=0.5), 1, 8)
    path = tmp_path / "lo.wav"
    pcm16(path, 2000, 0.5 * x / np.max(np.abs(x)))
    code, _, err = run(capsys, "fit", path, "--spectrum", "1", "--spectrum-max-hz", "1500")
    assert code == 2 and "stopped before the fit" in err
    assert seen["weights"].spectrum_max_hz == 1000 and seen["band"] == 1000
    assert any("--spectrum-max-hz 1500 Hz lowered to 1000 Hz" in n for n in seen["notes"])


# --- 10. a pure tone is not a voice --------------------------------------------------------


@pytest.mark.parametrize("command", COMMANDS)
def test_a_pure_tone_is_refused(command, tmp_path, capsys):
    """A 200 Hz tone was "47 of 47 frames voiced", F1 187 and F2 216 Hz at 2.5 Hz bandwidths:
    refused (exit 2, nothing written), the reason named."""
    path = tmp_path / "tone.wav"
    t = np.arange(8000) / 16000
    pcm16(path, 16000, 0.5 * np.sin(2 * np.pi * 200 * t))
    png = tmp_path / "t.png"
    code, out, err = run(capsys, command, path, "--plot", png)
    assert code == 2 and out == "" and "not voice-like" in err and "single harmonic" in err
    assert not png.exists()


def test_harmonic_contrast_tells_a_tone_from_a_voice():
    """The criterion on signals whose harmonics are known by construction: a vowel (an LF
    pulse train through four resonances) has its second-strongest harmonic within 10 dB of
    the strongest; a pure tone (any of the F0 range), with noise only 10 dB below it or
    not, more than 20 dB below."""
    fs = 10000.0
    t = np.arange(5000) / fs
    rng = np.random.default_rng(5)
    tones = [0.5 * np.sin(2 * np.pi * f * t) for f in (90.0, 200.0, 440.0)]
    tones.append(tones[1] + 0.11 * rng.standard_normal(len(t)))  # 10 dB SNR
    for x in tones:
        c = harmonic_contrast_db(x, fs, voicing(x, fs))
        assert np.nanmedian(c) < TONE_CONTRAST_DB
    for f0 in (100.0, 220.0, 350.0):
        x = signal.resample_poly(vowel(f0, 16000.0, dur=0.5), 5, 8)
        c = harmonic_contrast_db(x, fs, voicing(x, fs))
        assert np.nanmedian(c) > -10.0


# --- 11. a fit that did not succeed exits 3 ---------------------------------------------


@pytest.mark.slow  # ~12 s: the start's orbit and its sensitivities are computed in full
def test_a_fit_ipopt_did_not_finish_exits_3(capsys, monkeypatch):
    """--no-check and IPOPT stopped by its iteration limit (one iteration: its own status
    says it did not converge): success false, one warning line on stderr, exit 3 (it
    exited 0)."""
    import casvoice.inverse.glottis_fit as gf

    ipopt = gf.ipopt_least_squares
    monkeypatch.setattr(gf, "ipopt_least_squares", lambda *a, **k: ipopt(*a, **k, max_iter=1))
    code, out, err = run(capsys, "fit", DATA / "arctic_a0007_excerpt.wav", "--no-check", "--json")
    res = json.loads(out)
    assert code == 3 and res["success"] is False and res["check"] is None
    lines = err.splitlines()
    warnings = [line for line in lines if "warning" in line]
    assert len(warnings) == 1 and warnings[0].startswith("casvoice fit: warning: IPOPT did not")
    # the rest of stderr is the progress: one line per stage, in order (not a terminal, so
    # no evaluation counter), and the warning last
    stages = [line.split("] ", 1)[1].split(":")[0] for line in lines[:-1]]
    assert stages == ["inverse filtering", "start orbit", "fit"] and lines[-1] == warnings[0]


# --- the closures of voiced runs a frame apart (found on s_egg_test.wav) -------------------


def test_closures_of_runs_one_frame_apart_come_once_and_in_order():
    """Two voiced runs with one unvoiced frame between them overlap by most of a frame:
    the closures in the overlap were found twice, out of order, and the pulse search raised
    ValueError (fit of s_egg_test.wav's speech channel). Now each closure comes once, in
    order, and every true one (the LF train's te) is found within a sample."""
    fs = 10000.0
    flow, _, te = lf_train(150.0, fs, dur=0.6, jitter=0.0)
    vc = voicing(flow, fs)
    assert vc.voiced.all()
    vc.voiced[len(vc.voiced) // 2] = False
    g = glottal_instants(flow, fs, vc)
    assert np.all(np.diff(g.all_gci_s) > 0.5 / 150.0)
    inner = te[(te > g.all_gci_s[0] + 1e-3) & (te < g.all_gci_s[-1] - 1e-3)]
    err = np.min(np.abs(g.all_gci_s[:, None] - inner[None, :]), axis=0)
    assert np.all(err < 1 / fs)


def test_the_reader_names_the_file_for_any_failure(tmp_path):
    """A fmt chunk SciPy cannot decode (a float of 24 bits) is a DataFileError naming the
    file, not SciPy's ValueError."""
    path = tmp_path / "f24.wav"
    pcm16(path, 16000, vowel(120.0, 16000.0, dur=0.3))
    b = header_fields(path)
    b[20:22] = struct.pack("<H", 3)  # IEEE float
    b[34:36] = struct.pack("<H", 24)
    path.write_bytes(bytes(b))
    with pytest.raises(DataFileError, match=f"{path} is not a readable WAV"):
        read_audio(path)


def test_both_file_modes_share_one_default_analysis(capsys):
    """``iaif FILE`` and ``fit FILE`` default to the same analysis (QCP, exact integration:
    the one the EGG scores chose); their --help say so."""
    from casvoice.cli import build_parser, main
    from casvoice.cli._recording import DEFAULT_LIP, DEFAULT_METHOD

    assert (DEFAULT_METHOD, DEFAULT_LIP) == ("qcp", 1.0)
    for command in ("iaif", "fit"):
        with pytest.raises(SystemExit):
            build_parser().parse_args([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "quasi-closed-phase analysis (QCP) (default)" in text and "(1); 1" in text
    code = main(["iaif", str(DATA / "aaaa02_excerpt.wav"), "--json"])
    assert code == 0 and json.loads(capsys.readouterr().out)["method"] == "qcp"
