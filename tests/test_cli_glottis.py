"""The simulate / presets / bench commands: JSON contract, exit status, files."""

import json

import numpy as np
import pytest

from casvoice.cli import main

KEYS = {
    "f0_hz",
    "open_quotient",
    "mean_flow_lps",
    "pulse_skew",
    "periods",
    "steps",
    "duration_s",
    "wall_s",
}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_json_contract(capsys, tmp_path):
    npz, png = tmp_path / "run.npz", tmp_path / "run.png"
    code, out, _ = run(
        capsys, "simulate", "--duration", "0.2", "--json", "--out", str(npz), "--plot", str(png)
    )
    assert code == 0
    res = json.loads(out)
    assert KEYS <= set(res)
    assert 100 < res["f0_hz"] < 140 and res["periods"] >= 8
    assert res["duration_s"] == pytest.approx(0.2, abs=2e-5)
    data = np.load(npz)
    assert data["x"].shape == (res["steps"] + 1, 9)
    assert png.stat().st_size > 10_000


def test_set_changes_the_physics(capsys):
    _, out, _ = run(
        capsys,
        "simulate",
        "--duration",
        "0.3",
        "--json",
        "--set",
        "k11=682",
        "--set",
        "k21=682",
        "--set",
        "k12=379.5",
        "--set",
        "k22=379.5",
        "--set",
        "g=2e-4",
        "--set",
        "p_sub=1800",
    )
    stiff = json.loads(out)["f0_hz"]
    _, out, _ = run(capsys, "simulate", "--duration", "0.3", "--json")
    assert stiff > 1.5 * json.loads(out)["f0_hz"]


@pytest.mark.parametrize(
    "argv,word",
    [
        (["--set", "m99=1"], "unknown parameter"),
        (["--set", "m11=-2"], "m11"),
        (["--set", "g"], "PARAM=VALUE"),
        (["--dt", "1e-3"], "step condition"),
        (["--preset", "none"], "available"),
    ],
)
def test_user_errors_exit_2(capsys, tmp_path, argv, word):
    out_file = tmp_path / "x.npz"
    code, out, err = run(capsys, "simulate", "--duration", "0.1", "--out", str(out_file), *argv)
    assert code == 2
    assert word in err
    assert not out_file.exists() and not list(tmp_path.iterdir())  # nothing half-written


def test_presets_list_and_show(capsys):
    code, out, _ = run(capsys, "presets", "--json")
    assert code == 0 and {"glottis", "glottis-asym"} <= set(json.loads(out)["presets"])
    code, out, _ = run(capsys, "presets", "--show", "glottis-asym", "--json")
    res = json.loads(out)
    assert res["parameters"]["m21"] == pytest.approx(1.2 * res["parameters"]["m11"])
    code, out, _ = run(capsys, "presets", "--show", "glottis")
    assert "k_H" in out and "N/m^1.5" in out


def test_bench_quick(capsys):
    code, out, _ = run(capsys, "bench", "--quick", "--json")
    assert code == 0
    res = json.loads(out)
    engines = [r["engine"] for r in res["glottis"]]
    assert any("oracle" in e for e in engines) and len(engines) == 5
    assert all(r["us_per_step"] > 0 for r in res["glottis"])
    o = res["orbits"]
    assert o["state_size"] == 210 and o["coupled_orbit_s"] > 0
    assert o["tube_branch"]["points"] >= 4 and o["tube_branch"]["wall_s"] > 0
    assert res["sweep"]["ratio"] > 1 and res["sweep"]["points"] == 8
    assert res["shell"]["iaif"]["rate_hz"] == 50000 and res["shell"]["iaif"]["wall_s"] > 0


def test_coupled_main_job_writes_wav_and_figure(capsys, tmp_path):
    from scipy.io import wavfile

    wav, png = tmp_path / "voice.wav", tmp_path / "voice.png"
    code, out, _ = run(
        capsys,
        "simulate",
        "--preset",
        "feedback",
        "--duration",
        "0.2",
        "--json",
        "--wav",
        str(wav),
        "--plot",
        str(png),
    )
    assert code == 0
    res = json.loads(out)
    assert KEYS <= set(res) and res["feedback"] is True and res["geometry"] == "oe"
    rate, audio = wavfile.read(wav)
    assert rate == 44100 and audio.dtype == np.int16 and len(audio) > 0.09 * rate
    assert 0.85 * 32767 < np.max(np.abs(audio)) <= 32767
    assert png.stat().st_size > 10_000


def test_coupled_geometry_option_and_errors(capsys, tmp_path):
    code, out, err = run(
        capsys,
        "simulate",
        "--preset",
        "feedback",
        "--geometry",
        "uniform",
        "--length",
        "0.17",
        "--area",
        "3e-4",
        "--duration",
        "0.05",
        "--wav",
        str(tmp_path / "v.wav"),
    )
    assert code == 2 and "step condition" in err and "accurate" in err
    assert not list(tmp_path.iterdir())
    code, _, err = run(capsys, "simulate", "--preset", "glottis", "--geometry", "oe")
    assert code == 2 and "coupled preset" in err
