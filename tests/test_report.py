"""``casvoice report`` (issue 20 item 1): every section present and every verdict computed from
its rows, the page self-contained, bad --out refused before any work, a failing section
shown as failed while the rest builds, an interrupted report leaving no file."""

import html
import json
import re

import numpy as np
import pytest

import casvoice.report as report_pkg
from casvoice.cli import main
from casvoice.report import SECTIONS, build_report
from casvoice.report.core import NOT_STEPPED, Row, Section


def test_rows_compare_with_the_thesis_code_first_and_state_their_tolerance():
    r = Row("F0", "Hz", thesis=118.0, thesis_code=117.5, thesis_scheme=117.6, accurate=117.9,
            tolerance=0.01)
    assert r.reference == ("thesis code", 117.5) and r.value == ("thesis scheme", 117.6)
    assert r.difference == pytest.approx(0.1 / 117.5) and r.passed
    a = Row("OQ", "", thesis=0.5, accurate=0.56, tolerance=0.03, relative=False)
    assert a.reference == ("thesis", 0.5) and a.value == ("accurate scheme", 0.56)
    assert a.difference == pytest.approx(0.06) and a.passed is False
    e = Row("OQ", "", thesis=0.9, accurate=0.8, tolerance=0.1, relative=False,
            other=("EGG", 0.65))
    assert e.reference == ("EGG", 0.65) and e.passed is False
    assert Row("x", "", accurate=1.0).passed is None  # nothing to compare with
    s = Section("k", "t", rows=[r, a], explanation="because")
    assert s.verdict == "differs" and "OQ +0.06" in s.verdict_text()
    assert s.verdict_text().endswith("because")


def test_the_quick_report_has_every_section_with_computed_verdicts(tmp_path, capsys):
    out = tmp_path / "report.html"
    code = main(["report", "--quick", "--out", str(out), "--json"])
    res = json.loads(capsys.readouterr().out)
    assert [s["key"] for s in res["sections"]] == [k for k, _, _ in SECTIONS]
    assert res["seconds"] < 60
    for s in res["sections"]:
        assert s["verdict"] in ("reproduced", "differs", "not compared", "failed")
        if s["verdict"] == "failed":
            continue
        checked = [r for r in s["rows"] if r["passed"] is not None]
        for r in checked:  # each row's verdict is its numbers' (not a typed word)
            assert r["passed"] == (abs(r["difference"]) <= r["tolerance"])
        want = ("not compared" if not checked else
                "reproduced" if all(r["passed"] for r in checked) else "differs")
        assert s["verdict"] == want, s["key"]
    assert code == (3 if res["failed"] else 0)
    page = out.read_text(encoding="utf-8")
    for _, title, _ in SECTIONS:
        assert html.escape(title) in page
    n_fig = sum(s["figures"] for s in res["sections"])
    assert n_fig >= 6 and page.count("data:image/png;base64,") == n_fig
    assert not re.search(r'(src|href)="(https?:)?//', page) and "<script" not in page
    # an empty scheme column says why: the stiffness inversion steps no scheme, the EGG
    # rows are a recording's
    why = {s["key"]: {r["schemes"] for r in s["rows"]} for s in res["sections"]}
    assert why["stiffness"] == {NOT_STEPPED}
    assert html.escape(f"– ({NOT_STEPPED})") in page


@pytest.mark.parametrize("where", ["missing/report.html", "report.txt"])
def test_a_bad_out_is_refused_before_any_work(tmp_path, capsys, where):
    code = main(["report", "--quick", "--out", str(tmp_path / where)])
    err = capsys.readouterr().err
    assert code == 2 and "--out" in err
    assert list(tmp_path.iterdir()) == []


def test_a_failing_section_is_shown_failed_and_the_rest_builds(tmp_path, capsys, monkeypatch):
    def broken(s, quick):
        raise RuntimeError("the optional extra is missing")

    keep = [x for x in SECTIONS if x[0] == "stiffness"]
    monkeypatch.setattr(report_pkg, "SECTIONS", (*keep, ("broken", "A broken one", broken)))
    out = tmp_path / "r.html"
    code = main(["report", "--quick", "--out", str(out), "--json"])
    captured = capsys.readouterr()
    res = json.loads(captured.out)
    assert code == 3 and res["failed"] == ["broken"]
    assert "broken (RuntimeError: the optional extra is missing" in captured.err
    assert res["sections"][0]["verdict"] == "reproduced"
    assert "failed: RuntimeError: the optional extra is missing" in out.read_text()


def test_an_interrupted_report_leaves_no_file(tmp_path, monkeypatch):
    def interrupted(s, quick):
        raise KeyboardInterrupt

    monkeypatch.setattr(report_pkg, "SECTIONS", (("stop", "Stopped", interrupted),))
    out = tmp_path / "r.html"
    with pytest.raises(KeyboardInterrupt):
        build_report(quick=True)
    code = main(["report", "--quick", "--out", str(out)])
    assert code == 130 and not out.exists() and list(tmp_path.iterdir()) == []


def test_the_thesis_codes_straight_tube_f0_is_read_by_set_for_the_specs_tube():
    from casvoice.report.thesis_results import code_tube_f0
    from casvoice.thesis_values import THESIS_CODE

    # the table itself, read here on its own: set, mouth area, length, F0 by openings
    with open(THESIS_CODE / "thesis-code-straight-tube.tsv", encoding="utf-8") as f:
        rows = [line.rstrip("\n").split("\t") for line in f][1:]
    for number in (1, 2):
        want = {round(float(r[2]), 3): float(r[3]) for r in rows
                if r[0] == str(number) and r[1] == "3.5e-05" and r[3] != "NaN"}
        got = code_tube_f0(f"set{number}")
        assert got == pytest.approx(want) and len(got) == len(want)
    set1, set2 = code_tube_f0("set1"), code_tube_f0("set2")
    # no closure (no F0) at 0.22 and 0.29-0.32 m: left out; the wide 3e-4 tube not mixed in
    assert not {0.22, 0.29, 0.30, 0.31, 0.32, 0.39} & set1.keys()
    assert set1[0.24] == pytest.approx(120.6723)  # 120.7869 is the 3e-4 tube's
    # the issue: the code's set 2 reaches 449 Hz, at 0.19 m, and stops (neglog) at 0.29-0.38
    assert max(set2, key=set2.get) == 0.19 and set2[0.19] == pytest.approx(449.2, abs=0.1)
    assert not any(0.285 < L < 0.385 for L in set2)


def test_regime_counts_count_each_regime_and_the_failed_points():
    from casvoice.experiments.regime_map import Axis, MapModel, RegimeMap
    from casvoice.report.thesis_results import regime_counts
    from casvoice.sweeps import PointResult, SweepResult

    regimes = ["periodic", "chaotic", "periodic", "period-k", "periodic"]
    pts = [PointResult({"x": float(i), "y": 0.3}, "ok", {"regime": r})
           for i, r in enumerate(regimes)]
    pts.append(PointResult({"x": 5.0, "y": 0.3}, "failed", error={"type": "X", "message": "m"}))
    rmap = RegimeMap(Axis("p_sub", 0.0, 5.0, 6), Axis("length", 0.3, 0.3, 1),
                     MapModel(case="set2"), "independent", SweepResult(pts))
    assert regime_counts(rmap) == {"periodic": 3, "period-k": 1, "chaotic": 1, "failed": 1}
    assert list(regime_counts(rmap)) == ["periodic", "period-k", "chaotic", "failed"]


def test_the_straight_tubes_show_the_period_2_stretch_by_both_conventions():
    """Set 1 at 0.33 and 0.36 m: the glottis opens every other cycle, so F0 by openings (the
    thesis code's definition, and its value) is half the cycle rate of ΔW1."""
    from casvoice.report.thesis_results import code_tube_f0

    (s,) = build_report(quick=True, only=["tubes"]).sections
    assert s.failed is None
    rows = {r.quantity: r for r in s.rows}
    code = code_tube_f0("set1")
    for length in (0.33, 0.36):
        by_openings = rows[f"set1, {length:.2f} m: F0 by openings"]
        by_cycles = rows[f"set1, {length:.2f} m: F0 by cycles of ΔW1 (period-2)"]
        assert by_openings.thesis_code == code[length] and by_openings.passed
        assert by_cycles.accurate == pytest.approx(2 * by_openings.accurate, rel=1e-3)
    # outside the stretch one opening a cycle: no second row
    assert not any(q.startswith("set1, 0.50 m: F0 by cycles") for q in rows)
    # the thesis' F1 ≈ 3F0 (set 1) and F1 ≈ 2F0 (set 2) claims, computed: F0 rises onto
    # F1/k by the code's own 14.06 and 13.22 Hz (its table, read here) and sits within the
    # sweeps' lock tolerance of the line there
    set2 = code_tube_f0("set2")
    onto3 = rows["set 1: rise of F0 by openings from 0.28 m onto F1 ≈ 3F0 (0.23 m)"]
    along2 = rows["set 2: rise of F0 by openings along F1 ≈ 2F0 (0.17 → 0.16 m)"]
    assert onto3.thesis_code == pytest.approx(code[0.23] - code[0.28]) and onto3.passed
    assert along2.thesis_code == pytest.approx(set2[0.16] - set2[0.17]) and along2.passed
    assert along2.thesis == 8.5  # printed; its own code gives 13.2 Hz on this tube
    # the locks onto F1, computed on the thesis code's F0 and on casvoice's: set 2's spans
    # more of F1 than set 1's ("much longer")
    longer = rows["the lock's F1 range, set 2 over set 1 (the thesis: set 2 \"remains locked "
                  "in to F1 much longer\")"]
    assert longer.thesis_code > 1 and longer.passed
    for label, k in (("set1, 0.23 m", 3.0), ("set2, 0.16 m", 2.0)):
        ratio = rows[f"{label}: F1 / F0 by openings (on F1 ≈ {int(k)}F0)"]
        assert ratio.reference == (f"the line F1 = {int(k)}F0", k) and ratio.passed
    assert len(s.figures) == 2  # F0 against the length, and the orbit diagram


def test_the_orbit_diagram_splits_where_the_thesis_code_opens_every_other_cycle():
    """The orbit diagram's column at set 1, 0.36 m holds two levels of ΔW1's maxima (the
    period-2 orbit: the thesis code's own F0 there is half the cycle rate, the row above) and
    at 0.50 m one (a period-1 orbit, one opening a cycle in the code's run too)."""
    from casvoice.report.thesis_results import orbit_extrema

    def levels(values, tol=0.02):  # mm: the two levels are 0.2 mm apart, the fixed grid's
        # jitter of one level is under 1 µm
        v = np.sort(values)
        return 1 + int(np.sum(np.diff(v) > tol))

    two, _ = orbit_extrema("set1", 0.36)
    one, _ = orbit_extrema("set1", 0.50)
    assert levels(one) == 1 and levels(two) == 2


def test_the_map_section_reads_and_completes_a_map_store(tmp_path, capsys):
    """--map-store: the first report computes the quick map into the store, the second reads
    it (no point computed again) and shows the same counts; a store of another grid fails
    the section, naming the file, and the report still builds."""
    store = tmp_path / "set2.jsonl"
    out = tmp_path / "r.html"
    argv = ["report", "--quick", "--only", "map", "--out", str(out), "--map-store", str(store),
            "--json"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)["sections"][0]
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out)["sections"][0]
    assert "(0 points computed now)" in out.read_text(encoding="utf-8")
    assert [r["accurate"] for r in again["rows"]] == [r["accurate"] for r in first["rows"]]
    assert sum(r["accurate"] for r in again["rows"]) == 12 * 12
    other = tmp_path / "other.jsonl"
    assert main(["map", "--case", "set2", "--x", "p_sub=1000:1100:2", "--y",
                 "length=0.3:0.3:1", "--out", str(other), "--workers", "1", "--json"]) == 0
    capsys.readouterr()
    assert main([*argv[:-3], "--map-store", str(other), "--json"]) == 3
    res = json.loads(capsys.readouterr().out)
    assert res["failed"] == ["map"] and str(other) in res["sections"][0]["failed"]
