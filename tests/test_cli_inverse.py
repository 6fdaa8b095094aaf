"""``casvoice stiffness`` and ``casvoice modes`` through casvoice.cli.main."""

from __future__ import annotations

import json

import pytest

from casvoice.cli import main


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_stiffness_json(capsys):
    assert main(["stiffness", "--f1", "100", "--f2", "105", "--json"]) == 0
    out = _json(capsys)
    assert {"k1", "k2", "f1_hz", "f2_hz", "branches"} <= set(out)
    assert out["k1"] == pytest.approx(124.0, rel=0.01)
    assert out["k2"] == pytest.approx(69.0, rel=0.01)
    assert out["f1_hz"] == pytest.approx(100.0, rel=1e-9)
    assert out["f2_hz"] == pytest.approx(105.0, rel=1e-9)
    assert set(out["branches"]) == {"thesis", "other"}
    assert out["branches"]["other"]["k1"] == pytest.approx(136.4642, rel=1e-6)


def test_stiffness_other_branch_and_fold(capsys):
    args = [
        "stiffness",
        "--f1",
        "100",
        "--f2",
        "105",
        "--l",
        "0.35",
        "--branch",
        "other",
        "--preset",
        "glottis-asym",
        "--fold",
        "2",
        "--json",
    ]
    assert main(args) == 0
    out = _json(capsys)
    assert out["branch"] == "other" and out["fold"] == 2
    assert (out["f1_hz"], out["f2_hz"]) == pytest.approx((100.0, 105.0), rel=1e-9)


def test_stiffness_text(capsys):
    assert main(["stiffness", "--f1", "100", "--f2", "105"]) == 0
    text = capsys.readouterr().out
    assert "k1 = 124.589" in text and "admissible l/L" in text


def test_stiffness_no_solution_exit_2(capsys):
    assert main(["stiffness", "--f1", "100", "--f2", "105", "--l", "0.3", "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "0.328747 <= l/L <= 0.360477" in cap.err
    assert "f2/f1 >=" in cap.err


def test_stiffness_bad_input_exit_2(capsys):
    assert main(["stiffness", "--f1", "105", "--f2", "100"]) == 2
    assert "f1 < f2" in capsys.readouterr().err


def test_modes_json(capsys, tmp_path):
    png = tmp_path / "modes.png"
    assert main(["modes", "--preset", "glottis-asym", "--plot", str(png), "--json"]) == 0
    out = _json(capsys)
    assert set(out["frequencies_hz"]) == {"fold1", "fold2"}
    assert out["frequencies_hz"]["fold1"] == pytest.approx([99.7739256, 105.0960613], rel=1e-8)
    assert out["frequencies_hz"]["fold2"][0] < out["frequencies_hz"]["fold1"][0]
    assert len(out["mode_shapes"]["fold1"]) == 2 and len(out["mode_shapes"]["fold1"][0]) == 2
    assert png.stat().st_size > 1000


def test_modes_text_and_unknown_preset(capsys):
    assert main(["modes"]) == 0
    assert "fold1 mode 1: 99.7739 Hz" in capsys.readouterr().out
    assert main(["modes", "--preset", "nope"]) == 2
    assert "unknown preset" in capsys.readouterr().err
