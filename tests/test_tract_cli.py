"""``casvoice formants`` / ``casvoice geometry``: the JSON contract and exit statuses."""

from __future__ import annotations

import json

import numpy as np
import pytest

from casvoice.cli import main
from casvoice.tract.resonances import quarter_wave


def _run(capsys, *argv):
    status = main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


def test_formants_uniform_json(capsys):
    status, out, _ = _run(capsys, "formants", "--geometry", "uniform", "--length", "0.17",
                          "--area", "3e-4", "--json")
    assert status == 0
    res = json.loads(out)
    f = np.array(res["formants_hz"])
    assert len(f) == 4 and np.all(np.abs(f / quarter_wave(0.17) - 1) < 1e-3)
    assert res["mouth"] == "dirichlet" and "bandwidths_hz" not in res


def test_formants_expansion_resistive_json(capsys):
    status, out, _ = _run(capsys, "formants", "--geometry", "expansion", "--length", "0.3",
                          "--mouth", "resistive", "--count", "3", "--json")
    assert status == 0
    res = json.loads(out)
    assert len(res["formants_hz"]) == 3 and len(res["bandwidths_hz"]) == 3
    assert all(b > 0 for b in res["bandwidths_hz"])
    assert res["formants_hz"][0] > 343 / (4 * 0.3)


def test_formants_uncurved_default_text(capsys):
    status, out, _ = _run(capsys, "formants", "--uncurved", "--elements", "50")
    assert status == 0 and "F4" in out and "uncurved" in out


def test_formants_csv_file(capsys, tmp_path):
    p = tmp_path / "tube.csv"
    p.write_text("s [cm], area [cm^2]\n0, 3\n17, 3\n")
    status, out, _ = _run(capsys, "formants", "--geometry", str(p), "--json")
    assert status == 0
    assert json.loads(out)["formants_hz"][0] == pytest.approx(343 / 0.68, rel=1e-3)


def test_geometry_json_and_plot(capsys, tmp_path):
    png = tmp_path / "g.png"
    status, out, _ = _run(capsys, "geometry", "--geometry", "oe", "--plot", str(png), "--json")
    assert status == 0
    res = json.loads(out)
    for key in ("length", "A_o", "A_m", "C_iner", "C_VT", "max_eta"):
        assert key in res
    assert res["C_iner"] == pytest.approx(3.30e3, rel=1e-3)
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("argv, pattern", [
    (("formants", "--geometry", "nowhere"), "unknown geometry"),
    (("formants", "--geometry", "missing.csv"), "cannot read"),
    (("formants", "--geometry", "uniform", "--area", "-1"), "area"),
    (("formants", "--count", "0"), "--count"),
    (("geometry", "--geometry", "oe", "--length", "0.2"), "--length"),
])
def test_bad_input_exit_status_2(capsys, argv, pattern):
    status, _, err = _run(capsys, *argv)
    assert status == 2 and pattern in err
