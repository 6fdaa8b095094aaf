"""Every command's --help names its outputs (issue 20 item 7): an "outputs:" section before
the exit statuses, naming each file option it has; and, run with --json, every top-level key
a command prints is named there (the printed object is the truth the help must not drift
from)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from casvoice.cli import build_parser, main
from casvoice.cli.outputs_help import OUTPUTS

DATA = Path(__file__).resolve().parent / "data"

#: The options by which a command writes a file.
FILE_OPTIONS = ("--out", "--plot", "--wav", "--csv", "--flow-wav", "--spectrum-plot")


@pytest.fixture(scope="module")
def commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.choices and "simulate" in a.choices)
    return sub.choices


def section(commands, name: str) -> str:
    """The outputs section of ``casvoice NAME --help``, whitespace collapsed."""
    text = commands[name].format_help()
    assert "\noutputs:\n" in text, name
    start, end = text.index("\noutputs:\n"), text.index("\nexit status:\n")
    assert start < end, f"{name}: the outputs section must come before the exit statuses"
    return " ".join(text[start:end].split())


def named(key: str, text: str) -> bool:
    """``key`` appears in ``text`` as a whole name (not inside another, nor as --key)."""
    return re.search(rf"(?<![\w-]){re.escape(key)}(?![\w-])", text) is not None


def test_every_command_has_an_outputs_section_naming_its_files(commands):
    assert set(OUTPUTS) == set(commands), "a text for every command, none for another"
    for name, parser in commands.items():
        text = section(commands, name)
        assert "--json" in text, name
        files = text[text.index(" files"):]
        flags = {s for a in parser._actions for s in a.option_strings}
        for option in FILE_OPTIONS:
            if option in flags:
                assert option in files, f"{name} --help: {option} not among its files"
        if not flags & set(FILE_OPTIONS):
            assert files.startswith(" files: none"), name


def test_the_sweep_help_says_what_the_experiment_is(commands, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    listing = " ".join(capsys.readouterr().out.split())
    assert "spec §" not in commands["sweep"].format_help()
    assert "spec §6" not in listing and "straight-tube F0-F1 experiment (its Figs. 4.5-4.7" \
        in listing


def _printed(capsys, argv, ok=(0,)):
    code = main(argv)
    out = capsys.readouterr().out
    assert code in ok, argv
    return json.loads(out)


def _check_keys(commands, capsys, argv, nested=(), ok=(0,)):
    """Run ``argv`` with --json; every top-level key, and the keys of the dicts (or the
    first dict of the lists) under ``nested``, named in the command's outputs section
    (``ok``: the exit statuses expected)."""
    result = _printed(capsys, [*argv, "--json"], ok)
    text = section(commands, argv[0])
    missing = [k for k in result if not named(k, text)]
    for key in nested:
        inner = result[key][0] if isinstance(result[key], list) else result[key]
        missing += [f"{key}.{k}" for k in inner if not named(k, text)]
    assert not missing, f"casvoice {' '.join(argv)} prints keys its --help does not name: " \
        f"{missing}"
    return result, text


@pytest.mark.parametrize(
    "argv, nested",
    [
        (["presets"], ()),
        (["presets", "--show", "glottis"], ()),
        (["presets", "--show", "feedback"], ("geometry",)),
        (["stiffness", "--f1", "100", "--f2", "105"], ()),
        (["modes"], ()),
        (["formants"], ()),
        (["formants", "--mouth", "resistive"], ()),
        (["geometry"], ()),
        (["simulate", "--duration", "0.05"], ()),
        (["pulsefit"], ("lf",)),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_fast_commands_name_every_key_they_print(commands, capsys, argv, nested):
    _check_keys(commands, capsys, argv, nested)


def test_simulate_names_its_files_and_what_is_in_them(commands, capsys, tmp_path):
    npz, wav = tmp_path / "run.npz", tmp_path / "run.wav"
    result, text = _check_keys(commands, capsys, [
        "simulate", "--preset", "feedback", "--duration", "0.05", "--out", str(npz),
        "--wav", str(wav)])
    assert {"out", "wav", "feedback", "mouth_pressure_rms_pa"} <= set(result)
    with np.load(npz) as archive:
        missing = [k for k in archive.files if not named(k, text)]
        t, p = archive["t"], archive["p_mouth"]
    assert not missing, f"--out holds arrays its --help does not name: {missing}"
    # the RMS mouth pressure is the saved signal's over the run's second half by default ...
    half = np.sqrt(np.mean(p[t >= t[-1] / 2] ** 2))
    assert result["mouth_pressure_rms_pa"] == pytest.approx(half, rel=1e-12)
    # ... and after --skip when it is given (the onset included from 5 ms on)
    result, _ = _check_keys(commands, capsys, [
        "simulate", "--preset", "feedback", "--duration", "0.05", "--skip", "0.005"])
    assert result["mouth_pressure_rms_pa"] == pytest.approx(
        np.sqrt(np.mean(p[t >= 0.005] ** 2)), rel=1e-9)


def test_geometry_names_its_plot(commands, capsys, tmp_path):
    result, _ = _check_keys(commands, capsys, ["geometry", "--plot", str(tmp_path / "g.png")])
    assert "plot" in result


def test_a_coupled_iaif_names_every_key(commands, capsys):
    _check_keys(commands, capsys, ["iaif", "--duration", "0.2"])


@pytest.mark.slow
def test_iaif_of_a_recording_names_every_key_and_the_egg_block(commands, capsys, tmp_path):
    csv = tmp_path / "t.csv"
    result, text = _check_keys(
        commands, capsys, ["iaif", str(DATA / "aaaa02_excerpt.wav"), "--csv", str(csv)],
        nested=("frames", "voice_quality", "egg"))
    assert result["egg"] is not None and "csv" in result
    header = csv.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert not [c for c in header if not named(c, text)], "--csv columns not named"


@pytest.mark.slow
@pytest.mark.parametrize(
    "argv, nested",
    [
        (["orbit"], ("multipliers",)),
        (["sweep", "--lengths", "0.3", "--duration", "0.1", "--workers", "1"], ("points",)),
        (["map", "--x", "p_sub=800:800:1", "--y", "g=2e-4:2e-4:1", "--transient", "0.05",
          "--window", "0.05", "--workers", "1"], ("points", "model", "x")),
        (["continue", "--from", "800", "--to", "790", "--max-steps", "2"], ("points",)),
    ],
    ids=lambda v: v[0] if isinstance(v, list) else None,
)
def test_slower_commands_name_every_key_they_print(commands, capsys, argv, nested):
    # a continuation cut short by --max-steps exits 3, its points printed all the same
    _check_keys(commands, capsys, argv, nested, ok=(0, 3))
