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
    # the accurate step, with each form of its tract, beside the thesis step
    thesis, nodal, modal = res["coupled"]["rows"]
    assert "thesis" in thesis["engine"] and "nodal" in nodal["engine"]
    assert "modal" in modal["engine"] and res["coupled"]["modal_basis_ms"] > 0
    assert thesis["x_thesis"] == 1.0
    for accurate in (nodal, modal):
        assert accurate["x_thesis"] == pytest.approx(accurate["us_per_step"]
                                                     / thesis["us_per_step"])
    o = res["orbits"]
    assert o["state_size"] == 210 and o["coupled_orbit_s"] > 0
    assert o["tube_branch"]["points"] >= 4 and o["tube_branch"]["wall_s"] > 0
    # wall / the sum of the points' simulations: below 1 when the workers overlap them, so
    # only its being a finite positive number is asserted (speed is the benchmarks' job)
    sw = res["sweep"]
    assert sw["points"] == 8 and sw["simulation_s"] > 0
    assert sw["ratio"] == pytest.approx(sw["wall_s"] / sw["simulation_s"])
    wk = res["workers"]  # the pool's scaling beside the machine's, with its serial part
    assert wk["points"] == 16 and wk["serial_s"] >= 0 and wk["share_bound"] > 0
    assert wk["share"] == pytest.approx(wk["sweep_speedup"] / wk["machine_speedup"])
    assert res["shell"]["iaif"]["rate_hz"] == 50000 and res["shell"]["iaif"]["wall_s"] > 0
    egg = res["shell"]["egg"]  # a real voice with its EGG (the checkout's excerpt)
    assert egg["wall_s"] > 0 and egg["fit"] is None  # --quick leaves the fit out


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


@pytest.mark.parametrize(
    "argv,words",
    [
        (["--duration", "nan"], ["--duration", "finite", "s"]),
        (["--duration", "inf"], ["--duration", "finite", "s"]),
        (["--duration", "0"], ["--duration", "(0, inf) s"]),
        (["--duration=-1"], ["--duration", "(0, inf) s"]),
        (["--dt", "nan"], ["--dt", "finite", "s"]),
        (["--dt", "0"], ["--dt", "(0, 0.1] s"]),
        (["--dt", "0.5"], ["--dt", "(0, 0.1] s"]),
        (["--every", "0"], ["--every", "[1, 5000] steps"]),
        (["--every", "100000"], ["--every", "[1, 5000] steps"]),
        (["--skip", "nan"], ["--skip", "finite", "s"]),
        (["--skip=-0.01"], ["--skip", "[0, 0.1) s"]),
        (["--skip", "0.1"], ["--skip", "[0, 0.1) s"]),
        (["--set", "k11=nan"], ["k11", "finite", "N/m"]),
        (["--set", "p_sub=inf"], ["p_sub", "finite", "Pa"]),
        (["--set", "p_sub=1e6"], ["p_sub", "5000 Pa", "--set physiological=0"]),
        (["--every", "10", "--plot", "f.png"], ["--plot needs every step"]),
        (
            ["--preset", "feedback", "--geometry", "uniform", "--length", "nan"],
            ["--length", "finite", "m"],
        ),
        (
            ["--preset", "feedback", "--geometry", "uniform", "--length", "5"],
            ["--length", "(0, 3] m"],
        ),
        (
            ["--preset", "feedback", "--geometry", "uniform", "--area", "inf"],
            ["--area", "finite", "m^2"],
        ),
        (
            ["--preset", "feedback", "--geometry", "uniform", "--area", "0.1"],
            ["--area", "(0, 0.002] m^2"],
        ),
        (["--preset", "feedback", "--set", "n_elements=1"], ["n_elements", "[2, 1000]"]),
        (["--preset", "feedback", "--set", "n_elements=5000"], ["n_elements", "[2, 1000]"]),
        (["--preset", "feedback", "--set", "n_elements=50.5"], ["n_elements", "whole"]),
        (["--preset", "feedback", "--set", "theta=nan"], ["theta", "finite"]),
        (["--preset", "feedback", "--set", "theta=0"], ["theta", "(0, inf)"]),
        (["--preset", "feedback", "--set", "C_VT=-1"], ["C_VT", "kg/(m^2 s)"]),
        (["--preset", "feedback", "--set", "feedback=2"], ["feedback", "1 (on) or 0"]),
        (["--preset", "feedback", "--set", "geometry=1"], ["--set geometry", "--geometry"]),
    ],
)
def test_every_numeric_option_is_checked_before_any_work(capsys, tmp_path, argv, words):
    """NaN/inf and both bounds of every numeric option, with the unit; exit 2, one line,
    and nothing written."""
    argv = [tmp_path / a if a.endswith(".png") else a for a in argv]
    out_file = tmp_path / "x.npz"
    code, out, err = run(
        capsys, "simulate", "--duration", "0.1", "--out", str(out_file), *map(str, argv)
    )
    assert code == 2, (out, err)
    assert len(err.strip().splitlines()) == 1
    for w in words:
        assert w in err, (w, err)
    assert not list(tmp_path.iterdir())


def test_the_physiological_bound_lifted_on_the_command_line(capsys):
    code, out, _ = run(
        capsys,
        "simulate",
        "--duration",
        "0.05",
        "--set",
        "p_sub=6000",
        "--set",
        "physiological=0",
        "--scheme",
        "accurate",
        "--json",
    )
    assert code == 0 and json.loads(out)["steps"] == 2500
    code, out, _ = run(
        capsys,
        "simulate",
        "--preset",
        "feedback",
        "--duration",
        "0.02",
        "--set",
        "n_elements=100",
        "--set",
        "feedback=0",
        "--json",
    )
    assert code == 0 and json.loads(out)["feedback"] is False  # typed: a bool, not 0.0
