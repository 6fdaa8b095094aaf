"""Output files of the commands: every path is checked before any work (exit 2, a clear
message, nothing written), and the files of one command are written all or none."""

import json
import os

import numpy as np
import pytest

import casvoice.engines
import casvoice.engines.coupled
from casvoice.cli import main
from casvoice.cli._common import emit


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if a command gets as far as simulating."""

    def boom(*args, **kwargs):
        raise AssertionError("the output paths should have been refused before simulating")

    monkeypatch.setattr(casvoice.engines, "simulate", boom)
    monkeypatch.setattr(casvoice.engines.coupled, "_simulate_coupled", boom)


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _regular_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("not a folder")
    return f


@pytest.mark.parametrize(
    "option,name,word",
    [
        ("--plot", "x.xyz", ".png, .pdf or .svg"),
        ("--plot", "x", ".png, .pdf or .svg"),
        ("--out", "x.csv", ".npz"),
        ("--out", "FILE/x.npz", "not a folder"),
        ("--plot", "FILE/sub/x.png", "not a folder"),
        ("--out", "/proc/x.npz", "cannot create files in /proc"),
        ("--plot", "/proc/x.png", "cannot create files in /proc"),
        ("--plot", "/proc/casvoice-no-dir/x.png", "cannot create files in /proc"),
        ("--out", "DIR", "is a folder"),
    ],
)
def test_simulate_refuses_bad_outputs_before_running(
    capsys, tmp_path, no_simulation, option, name, word
):
    f = _regular_file(tmp_path)
    name = name.replace("FILE", str(f))
    if name == "DIR":
        (tmp_path / "d.npz").mkdir()
        name = tmp_path / "d.npz"
    ok = tmp_path / "ok.npz" if option != "--out" else tmp_path / "ok.png"
    other = "--plot" if option == "--out" else "--out"
    code, _, err = run(capsys, "simulate", "--duration", "0.05", other, ok, option, name)
    assert code == 2, err
    assert word in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["file.txt"] + (["d.npz"] if name == tmp_path / "d.npz" else [])
    )


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in read-only folders")
def test_read_only_folder(capsys, tmp_path, no_simulation):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, _, err = run(capsys, "simulate", "--duration", "0.05", "--out", ro / "x.npz")
        assert code == 2 and "not writable" in err
        assert not list(ro.iterdir())
    finally:
        ro.chmod(0o700)


def test_coupled_wav_refused_before_running(capsys, tmp_path, no_simulation):
    for wav, word in ((tmp_path / "v.mp3", ".wav"), ("/proc/v.wav", "/proc")):
        code, _, err = run(
            capsys, "simulate", "--preset", "feedback", "--duration", "0.05", "--wav", wav
        )
        assert code == 2 and word in err
    assert not list(tmp_path.iterdir())


def test_the_same_file_twice(capsys, tmp_path):
    png = tmp_path / "a.png"
    code, _, err = run(capsys, "sweep", "--plot", png, "--spectrum-plot", png)
    assert code == 2 and "--plot and --spectrum-plot both name" in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "argv,word",
    [
        (["sweep", "--out", "/proc/s.jsonl"], "/proc"),
        (["sweep", "--out", "s.json"], ".jsonl"),
        (["sweep", "--plot", "f.jpg"], ".png, .pdf or .svg"),
        (["sweep", "--spectrum-plot", "/proc/f.png"], "/proc"),
        (["iaif", "--plot", "f.xyz"], ".png, .pdf or .svg"),
        (["iaif", "--plot", "/proc/f.png"], "/proc"),
        (["pulsefit", "--plot", "f.txt"], ".png, .pdf or .svg"),
        (["modes", "--plot", "f.xyz"], ".png, .pdf or .svg"),
        (["modes", "--plot", "/proc/f.png"], "/proc"),
        (["geometry", "--plot", "FILE/g.png"], "not a folder"),
        (["geometry", "--plot", "g.gif"], ".png, .pdf or .svg"),
    ],
)
def test_every_command_checks_its_outputs_first(
    capsys, tmp_path, monkeypatch, no_simulation, argv, word
):
    f = _regular_file(tmp_path)
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("FILE", str(f)) for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2 and word in err, err
    assert [p.name for p in tmp_path.iterdir()] == ["file.txt"]


def test_all_or_none_when_a_later_output_fails(capsys, tmp_path, monkeypatch):
    import casvoice.plots

    def broken(sim):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(casvoice.plots, "glottis_summary", broken)
    npz, png = tmp_path / "new" / "deeper" / "run.npz", tmp_path / "run.png"
    with pytest.raises(RuntimeError, match="figure failed"):
        main(["simulate", "--duration", "0.05", "--out", str(npz), "--plot", str(png)])
    assert not list(tmp_path.iterdir())  # no npz, no temporaries, no folders made for them


def test_outputs_into_new_folders_and_the_npz_layout(capsys, tmp_path):
    from casvoice.results_io import COUPLED_FIELDS, FIELDS, load_npz

    npz, png = tmp_path / "a" / "b" / "run.npz", tmp_path / "c" / "run.svg"
    code, out, _ = run(
        capsys, "simulate", "--duration", "0.1", "--json", "--out", npz, "--plot", png
    )
    assert code == 0
    res = json.loads(out)
    assert res["out"] == str(npz) and res["plot"] == str(png)
    assert png.read_bytes().lstrip().startswith(b"<?xml")
    d = load_npz(npz)
    assert set(d) == set(FIELDS) and not set(COUPLED_FIELDS) & set(d)
    assert d["x"].shape == (res["steps"] + 1, 9) and d["t"].shape == (res["steps"] + 1,)
    assert d["state_names"][-1] == "v_o" and isinstance(d["dt"], float)
    assert d["scheme"] == "thesis" and len(d["parameter_names"]) == len(d["parameters"])
    assert d["switch_to_open"].dtype == bool
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a", "b", "c", "run.npz", "run.svg"]


@pytest.mark.parametrize("skip", [None, 0.04])
def test_wav_holds_the_whole_run_unless_skip(capsys, tmp_path, skip):
    from scipy.io import wavfile

    from casvoice.results_io import COUPLED_FIELDS, load_npz

    wav, npz = tmp_path / "v.wav", tmp_path / "v.npz"
    argv = [
        "simulate",
        "--preset",
        "feedback",
        "--duration",
        "0.1",
        "--json",
        "--wav",
        wav,
        "--out",
        npz,
    ]
    if skip is not None:
        argv += ["--skip", skip]
    code, out, _ = run(capsys, *argv)
    assert code == 0
    res = json.loads(out)
    rate, audio = wavfile.read(wav)
    expected = rate * (res["duration_s"] - (skip or 0.0))
    assert rate == 44100 and abs(len(audio) - expected) <= 2, (len(audio), expected)
    d = load_npz(npz)
    assert set(COUPLED_FIELDS) <= set(d) and d["p_mouth"].shape == d["t"].shape
    assert np.all(np.isfinite(d["p_mouth"]))


def test_json_is_standard_json(capsys):
    """--json prints RFC 8259 JSON: a non-finite number (NumPy's too, in any container) is
    null, not Python's NaN or Infinity, which jq and JavaScript refuse."""
    emit({"node": float("inf"), "rows": [np.float64("nan"), 1.5, (2, -np.inf)],
          "deep": {"a": np.array([1.0, np.inf]), "k": np.int64(3), "s": "x"}}, True)

    def refuse(constant):
        raise AssertionError(f"non-standard JSON constant {constant}")

    out = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert out == {"node": None, "rows": [None, 1.5, [2, None]],
                   "deep": {"a": [1.0, None], "k": 3, "s": "x"}}
