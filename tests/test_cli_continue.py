"""``casvoice continue``: the glottis' branch through the grazing, its JSON contract, files
and refusals."""

import json

import pytest

from casvoice.cli import main


def test_continue_through_the_grazing(capsys, tmp_path):
    out, png = tmp_path / "b.jsonl", tmp_path / "b.png"
    code = main(["continue", "--from", "320", "--to", "260", "--out", str(out), "--plot",
                 str(png), "--json"])
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert res["stopped"] == "range" and res["parameter"] == "p_sub"
    (g,) = [e for e in res["events"] if e["type"] == "grazing"]
    assert 280 < g["value"] < 290
    pts = res["points"]
    assert pts[0]["value"] == 320 and pts[-1]["value"] == pytest.approx(260)
    assert all(p["stable"] for p in pts)
    assert pts[0]["closes"] and not pts[-1]["closes"]
    assert pts[-1]["regime"] == "periodic-no-closure"
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert rows[0]["format"] == "casvoice-branch/1" and rows[-1]["record"] == "stop"
    points = [r for r in rows if r.get("record") == "point"]
    assert len(points) == len(pts) and points[-1]["value"] == pytest.approx(260)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args,msg", [
    (["--length", "0.3"], "needs --case"),
    (["--doubled"], "needs --case"),
    (["--preset", "feedback"], "glottis alone"),
    (["--parameter", "psub"], "unknown parameter"),
    (["--to", "320"], "must differ"),
    (["--set", "p_sub=500"], "fixes the parameter the branch is continued in"),
])
def test_continue_refusals(capsys, args, msg):
    argv = ["continue", "--from", "320", "--to", "300"]
    # a later --to overrides the first
    code = main(argv + args)
    assert code == 2 and msg in capsys.readouterr().err


def test_leaving_the_models_domain_is_a_named_stop_that_keeps_the_points(capsys, tmp_path):
    """k_H continued below 0: the corrector fails where the parameter turns non-physical; the
    command names the parameter and the bound, exits 3 (stopped before --to, results kept),
    and keeps every point in --out."""
    out = tmp_path / "kh.jsonl"
    code = main(["continue", "--parameter", "k_H", "--from", "730", "--to", "-100", "--ds",
                 "0.2", "--ds-max", "0.5", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 3
    assert "k_H" in captured.err and "non-physical" in captured.err and "kept" in captured.err
    res = json.loads(captured.out)
    assert res["stopped"] == "ds_min" and len(res["points"]) >= 3
    stored = [json.loads(line) for line in out.read_text().splitlines()[1:]]
    assert len([r for r in stored if r["record"] == "point"]) == len(res["points"])
    assert min(p["value"] for p in res["points"]) >= 0


#: The header the release before ``--case`` wrote (``continue --set set2``) for the tube
#: branch below, copied from such a file: files of that spelling must resume.
OLD_TUBE_HEADER = {"model": "tube", "set": "set2", "parameter": "length", "from": 0.24,
                   "direction": -1, "length": None, "mouth_area": 3.5e-05,
                   "inlet_length": 0.006, "level": None, "ds": 0.02, "ds_max": 0.05}


def test_continue_a_tube_branch(capsys, tmp_path):
    """The coupled model in the tube length: the JSON contract, the file, the plot; and the
    old spelling ``--set set2`` names the same problem as ``--case set2`` (with a note)."""
    out, png = tmp_path / "t.jsonl", tmp_path / "t.png"
    code = main(["continue", "--case", "set2", "--from", "0.24", "--to", "0.235", "--out",
                 str(out), "--plot", str(png), "--json"])
    assert code == 0
    captured = capsys.readouterr()
    assert "note" not in captured.err
    res = json.loads(captured.out)
    assert res["case"] == "set2" and res["parameter"] == "length" and res["stopped"] == "range"
    assert res["set"] == "set2"  # the field's old name, kept for one release
    pts = res["points"]
    assert pts[0]["length"] == 0.24 and pts[-1]["length"] == pytest.approx(0.235)
    for p in pts:
        assert {"length", "F1", "f0_hz", "stable", "multipliers_abs", "regime"} <= set(p)
        # locked onto the tube: F0 just below F1 (spec §6's lock-in), a stable closing orbit
        assert 0.95 * p["F1"] < p["f0_hz"] < p["F1"] and p["stable"] and p["closes"]
    assert pts[-1]["F1"] > pts[0]["F1"]  # a shorter tube resonates higher
    lines = out.read_text().splitlines()
    assert json.loads(lines[0])["meta"] == OLD_TUBE_HEADER
    # byte for byte (no --set: no "assign" key), so that the old files compare equal
    assert lines[0] == json.dumps({"format": "casvoice-branch/1", "meta": OLD_TUBE_HEADER})
    stored = [json.loads(line) for line in lines[1:]]
    assert len([r for r in stored if r["record"] == "point"]) == len(pts)
    assert png.stat().st_size > 10_000
    # the old spelling names the same branch file: resumed as with the new, nothing computed
    before, resumed = out.read_bytes(), {}
    for spelling in ("--case", "--set"):
        code = main(["continue", spelling, "set2", "--from", "0.24", "--to", "0.235", "--out",
                     str(out), "--json"])
        captured = capsys.readouterr()
        assert code == 0 and out.read_bytes() == before
        resumed[spelling] = json.loads(captured.out)
    assert "note: --set set2" in captured.err and "--case set2" in captured.err
    assert resumed["--set"] == resumed["--case"] and resumed["--set"]["resumed"] >= 2


@pytest.mark.parametrize("args,msg", [
    (["--from", "0.005", "--to", "0.1"], "inlet_length"),
    (["--parameter", "p_sub", "--from", "1800", "--to", "1700"], "needs the tube length"),
    (["--parameter", "length", "--length", "0.3", "--from", "0.3", "--to", "0.2"],
     "continuation parameter"),
    (["--sweep", "missing.jsonl", "--from", "0.3", "--to", "0.2"], "cannot read"),
    (["--set", "bogus=1", "--from", "0.3", "--to", "0.2"],
     "unknown glottis parameter(s) ['bogus'] to fix in set2's glottis; known:"),
    (["--assign", "bogus=1", "--from", "0.3", "--to", "0.2"], "unknown glottis parameter"),
    (["--set", "p_sub=-1", "--from", "0.3", "--to", "0.2"], "p_sub = -1 is non-physical"),
    (["--set", "C_iner=1", "--from", "0.3", "--to", "0.2"], "C_iner cannot be fixed"),
    (["--parameter", "p_sub", "--length", "0.24", "--set", "p_sub=1700", "--from", "1800",
      "--to", "1700"], "p_sub is the continuation parameter, and the glottis overrides fix it"),
    (["--set", "set1", "--from", "0.3", "--to", "0.2"], "two straight-tube cases"),
])
def test_continue_tube_refusals(capsys, args, msg):
    code = main(["continue", "--case", "set2", *args])
    assert code == 2 and msg in capsys.readouterr().err


def test_set_without_a_value_names_the_cases(capsys):
    """``--set set9``: neither PARAM=VALUE nor a case (the old spelling of one)."""
    code = main(["continue", "--from", "0.3", "--to", "0.2", "--set", "set9"])
    err = capsys.readouterr().err
    assert code == 2 and "--set expects PARAM=VALUE" in err and "--case (set1, set2)" in err


def test_an_unknown_case_is_refused_with_the_known_ones(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["continue", "--case", "set9", "--from", "0.3", "--to", "0.2"])
    assert exc.value.code == 2 and "'set1'" in capsys.readouterr().err


def test_continue_a_tube_in_a_glottis_parameter(capsys):
    """The coupled model in p_sub at a fixed tube: locked onto F1, F0 hardly moves."""
    code = main(["continue", "--case", "set2", "--parameter", "p_sub", "--length", "0.24",
                 "--from", "1800", "--to", "1700", "--json"])
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert res["parameter"] == "p_sub" and res["stopped"] == "range"
    pts = res["points"]
    assert pts[0]["value"] == 1800 and pts[-1]["value"] == pytest.approx(1700)
    assert {p["length"] for p in pts} == {0.24} and len({p["F1"] for p in pts}) == 1
    assert all(p["stable"] for p in pts)
    assert abs(pts[-1]["f0_hz"] - pts[0]["f0_hz"]) < 0.005 * pts[0]["f0_hz"]


def test_set_with_a_case_fixes_a_parameter_of_its_glottis(capsys, tmp_path):
    """``continue --case set2 --set p_sub=1700``: the branch of the case's glottis at 1700 Pa.
    Its first orbit is the orbit of the continuation in p_sub at that tube (no override) at
    1700 Pa, and not the case's own at 1800 Pa; the override is in the JSON and in the header
    (under "assign", as the glottis' branch files keep theirs); the old ``--assign``
    spelling names the same file and resumes it (with a note); another override, or none,
    is refused, the file untouched."""
    out = tmp_path / "t.jsonl"
    tube = ["continue", "--case", "set2", "--from", "0.24", "--to", "0.238", "--out", str(out),
            "--json"]
    code = main([*tube, "--set", "p_sub=1700"])
    captured = capsys.readouterr()
    assert code == 0 and "note" not in captured.err
    res = json.loads(captured.out)
    assert res["set_params"] == {"p_sub": 1700.0} and res["stopped"] == "range"
    meta = json.loads(out.read_text().splitlines()[0])["meta"]
    assert meta == {**OLD_TUBE_HEADER, "assign": {"p_sub": 1700.0}}
    first = {}
    for p_sub in ("1700", "1800"):  # the orbits at 0.24 m that start a p_sub branch there
        code = main(["continue", "--case", "set2", "--parameter", "p_sub", "--length", "0.24",
                     "--from", p_sub, "--to", str(float(p_sub) - 10), "--json"])
        assert code == 0
        first[p_sub] = json.loads(capsys.readouterr().out)["points"][0]["f0_hz"]
    assert res["points"][0]["f0_hz"] == pytest.approx(first["1700"], rel=1e-9)
    assert abs(first["1800"] - first["1700"]) > 0.1  # Hz: the override is not lost
    before = out.read_bytes()
    code = main([*tube, "--assign", "p_sub=1700"])
    captured = capsys.readouterr()
    assert code == 0 and "note: --assign is now --set" in captured.err
    assert out.read_bytes() == before and json.loads(captured.out)["resumed"] == len(res["points"])
    for other in (["--set", "p_sub=1750"], []):
        code = main([*tube, *other])
        assert code == 2 and "different branch" in capsys.readouterr().err
        assert out.read_bytes() == before
