"""The straight-tube F0–F1 experiment (spec §6): what is recorded, and the command."""

import json

import numpy as np
import pytest

from casvoice.cli import main
from casvoice.engines import simulate
from casvoice.experiments.straight_tube import TUBE_SETS, straight_tube_sweep, tube_point
from casvoice.tract import expansion
from casvoice.tract.resonances import formants, quarter_wave


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Set 1 at two lengths: F1 far above F0 (0.20 m) and F1 just above F0 (0.60 m)."""
    store = tmp_path_factory.mktemp("sweep") / "set1.jsonl"
    return straight_tube_sweep("set1", [0.2, 0.6], store, duration=0.4, workers=1), store


def test_recorded_f1_is_the_tube_resonance(sweep):
    res, _ = sweep
    for p in res.points:
        r = p.result
        assert r["F1"] == formants(expansion(r["length"]), 100, count=1)[0]
        # a closed–open tube with a narrow inlet: a little above the quarter-wave law c/4L
        qw = quarter_wave(r["length"], 1)[0]
        assert qw < r["F1"] < 1.05 * qw
        assert abs(r["F1_resistive"] - r["F1"]) < 0.01 * r["F1"] and r["B1_resistive"] > 0
        assert len(r["spectrum_db"]) == 401 and max(r["spectrum_db"]) == 0.0


def test_the_tube_is_the_spec_tube():
    """Spec §6: the tube expands to the mouth area of the realistic tract (the bundled oe),
    from its inlet area A(0); F1(length) within 2 % of the thesis' four anchor values."""
    from casvoice.tract.geometry import SPEC_TUBE_MOUTH_AREA, load

    oe = load("oe")
    assert SPEC_TUBE_MOUTH_AREA == oe.A_m
    for length, f1 in ((0.20, 438.8), (0.71, 123.2), (0.16, 560.0), (0.50, 175.0)):
        g = expansion(length)
        assert g.A_o == pytest.approx(oe.A_o, rel=1e-6) and g.A_m == oe.A_m
        assert abs(formants(g, 100, count=1)[0] / f1 - 1) < 0.02


def test_the_resonance_locks_f0_when_it_is_close(sweep):
    """With F1 just above F0 (0.60 m) the oscillation locks onto the resonance, far from its
    feed-forward F0 (thesis Fig. 4.5); far below F1 (0.20 m, F1 ≈ 3.8 F0) it does not.
    Both runs are periodic after the transient and close the glottis."""
    res, _ = sweep
    far, near = (p.result for p in res.points)
    assert abs(near["f0_hz"] - near["F1"]) < 0.02 * near["F1"]
    assert abs(near["f0_hz"] - near["f0_feedforward_hz"]) > 0.3 * near["f0_feedforward_hz"]
    assert far["F1"] > 3 * far["f0_hz"]
    for r in (far, near):
        assert r["closes"] and r["f0_source"] == "openings" and r["regime"] == "periodic"
        assert r["periods"] > 15 and r["period_spread"] < 1e-3


def test_oscillation_without_closure_gets_its_f0_from_the_signal():
    """Set 2 at 0.18 m: the folds oscillate without closing at ~450 Hz, as the thesis' own
    code also finds there (../shared/NOTES-continuation.md); pulse metrics have no opening to
    count, the signal still has its F0."""
    r = tube_point(0.18, "set2", duration=0.6)
    assert not r["closes"] and r["min_dW1"] > TUBE_SETS["set2"].glottis.eps
    assert r["f0_source"] == "signal" and 430 < r["f0_hz"] < 470
    assert r["open_quotient"] is None and r["regime"] != "steady"


def test_a_store_of_another_tube_is_refused(sweep):
    from casvoice.errors import DataFileError

    _, store = sweep
    with pytest.raises(DataFileError, match="different sweep"):
        straight_tube_sweep("set1", [0.2], store, duration=0.4, workers=1, mouth_area=3e-4)
    with pytest.raises(DataFileError, match="different sweep"):
        straight_tube_sweep("set1", [0.2], store, duration=0.4, workers=1, inlet_length=0.01)


def test_feed_forward_point_is_the_glottis_alone():
    """Without feedback the sweep's F0 is that of the glottis engine with the tube's lumped
    constants (the tube enters only through A_o, A_m, C_iner)."""
    from casvoice.analysis.metrics import pulse_metrics
    from casvoice.coupled_model import CoupledModel

    r = tube_point(0.3, duration=0.4, feedback=False)
    m = CoupledModel(glottis=TUBE_SETS["set1"].glottis, geometry=expansion(0.3))
    g = simulate(m.parameters, duration=0.4, scheme="accurate", x0=m.initial_state)
    assert r["f0_hz"] == pytest.approx(pulse_metrics(g, skip=0.2).f0_hz, rel=1e-9)
    assert r["f0_feedforward_hz"] == pytest.approx(r["f0_hz"], rel=1e-9)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_sweep_command_json_files_and_resume(capsys, tmp_path):
    store, png, spec = tmp_path / "s.jsonl", tmp_path / "f0f1.png", tmp_path / "spec.png"
    argv = ["sweep", "--case", "set2", "--lengths", "0.2,0.4", "--duration", "0.3",
            "--workers", "1", "--out", str(store), "--json"]
    code, out, _ = run(capsys, *argv, "--plot", str(png), "--spectrum-plot", str(spec))
    assert code == 0
    res = json.loads(out)
    assert res["computed"] == 2 and res["failed"] == []
    assert [p["length"] for p in res["points"]] == [0.2, 0.4]
    assert {"F1", "f0_hz", "open_quotient", "pulse_skew", "period_spread"} <= set(res["points"][0])
    assert png.stat().st_size > 10_000 and spec.stat().st_size > 10_000
    code, out, _ = run(capsys, *argv)
    assert code == 0 and json.loads(out)["computed"] == 0  # resumed: nothing left to run
    assert np.isclose(json.loads(out)["points"][1]["f0_hz"], res["points"][1]["f0_hz"])
    assert res["case"] == res["set"] == "set2"  # "set": the field's old name, for one release
    # the old spelling --set set2: the same sweep (its store resumed whole), with a note
    before, resumed = store.read_bytes(), json.loads(out)
    old = [a if a != "--case" else "--set" for a in argv]
    code, out, err = run(capsys, *old)
    assert code == 0 and "note: --set set2" in err and "--case set2" in err
    assert store.read_bytes() == before and json.loads(out) == resumed


@pytest.mark.parametrize("args,msg", [
    (["--lengths", "0.2:0.3"], "START:STOP:COUNT"),
    (["--out", "x.csv"], ".jsonl"),
    (["--plot", "x.txt"], ".png"),
    (["--lengths", "0.005", "--workers", "1"], "inlet"),  # refused when read, not run
    (["--set", "bogus=900"], "unknown glottis parameter(s) ['bogus'] to fix in set1's"),
    (["--set", "set9"], "a straight-tube case is --case (set1, set2)"),
    (["--case", "set1", "--set", "set2"], "two straight-tube cases"),
])
def test_sweep_command_errors(capsys, tmp_path, args, msg):
    code, out, err = run(capsys, "sweep", *args)
    assert code == 2 and msg in err


def test_a_carried_sweep_starts_each_tube_where_the_last_ended(tmp_path):
    """mode="carry": the second tube's run starts from the first's whole end state (the
    time, the glottis and the tract go on), and a resumed chain starts from the stored end
    state; the store records the order, so the reverse chain needs its own file."""
    from casvoice.errors import DataFileError

    store = tmp_path / "carry.jsonl"
    res = straight_tube_sweep("set2", [0.30, 0.28], store, mode="carry", duration=0.2)
    first, second = (p.result for p in res.points)
    t_index = 9  # the accurate scheme's carried state: x (9 numbers), t, mode, ...
    assert first["end_state"]["z"][t_index] == pytest.approx(0.2)
    assert second["end_state"]["z"][t_index] == pytest.approx(0.4)  # the time went on
    # interrupted after the first tube: the rerun starts the second from the stored state
    lines = store.read_text().splitlines(keepends=True)
    store.write_text("".join(lines[:2]))
    again = straight_tube_sweep("set2", [0.30, 0.28], store, mode="carry", duration=0.2)
    assert again.computed == 1
    assert again.points[1].result["f0_hz"] == second["f0_hz"]
    assert again.points[1].result["end_state"] == second["end_state"]
    # the order is part of the chain: the reverse one is another sweep, refused here
    with pytest.raises(DataFileError, match="different sweep"):
        straight_tube_sweep("set2", [0.28, 0.30], store, mode="carry", duration=0.2)


def test_hysteresis_command(capsys, tmp_path):
    out = tmp_path / "h.jsonl"
    code, text, _ = run(capsys, "sweep", "--case", "set2", "--lengths", "0.20,0.19",
                        "--duration", "0.2", "--mode", "hysteresis", "--workers", "1",
                        "--out", str(out), "--plot", str(tmp_path / "h.png"), "--json")
    assert code == 0
    res = json.loads(text)
    assert res["mode"] == "hysteresis" and len(res["points"]) == 2
    assert [p["length"] for p in res["forward"]] == [0.20, 0.19]
    assert [p["length"] for p in res["backward"]] == [0.19, 0.20]
    assert all("end_state" not in p and "spectrum_db" not in p for p in res["points"])
    for name in ("h.jsonl", "h.forward.jsonl", "h.backward.jsonl", "h.png"):
        assert (tmp_path / name).stat().st_size > 0
    # the text table shows both chains beside the independent runs (read from the stores)
    code, text, _ = run(capsys, "sweep", "--case", "set2", "--lengths", "0.20,0.19",
                        "--duration", "0.2", "--mode", "hysteresis", "--workers", "1",
                        "--out", str(out))
    assert code == 0 and "0 computed now" in text
    header = next(line for line in text.splitlines() if "length (m)" in line)
    assert "F0 fwd" in header and "F0 bwd" in header
    fwd = {p["length"]: p["f0_hz"] for p in res["forward"]}
    bwd = {p["length"]: p["f0_hz"] for p in res["backward"]}
    for length in (0.20, 0.19):
        row = next(line.split() for line in text.splitlines()
                   if line.strip().startswith(f"{length:.3f}"))
        assert row[6:8] == [f"{fwd[length]:.2f}", f"{bwd[length]:.2f}"]


def test_carried_chain_is_printed_in_its_order(capsys, tmp_path):
    """--mode carry prints the chain as it was carried (towards shorter tubes here), not
    sorted by length."""
    code, text, _ = run(capsys, "sweep", "--case", "set2", "--lengths", "0.20,0.19",
                        "--duration", "0.2", "--mode", "carry")
    assert code == 0 and "carried from 0.2 to 0.19 m" in text
    rows = [line.split()[0] for line in text.splitlines() if line.strip()[:5] in ("0.200",
                                                                                  "0.190")]
    assert rows == ["0.200", "0.190"]


def test_glottis_overrides_are_the_glottis_the_tube_sees():
    """``glottis={name: value}`` changes those parameters of the set's glottis and no other
    (against the glottis built here with dataclasses.replace), in the model, in the engine's
    parameters (beside the tube's lumped constants) and in the continuation's families;
    without overrides the set's glottis is used as it is."""
    from dataclasses import replace

    from casvoice.experiments.straight_tube import tube_family_maker, tube_model

    stiff = TUBE_SETS["set2"].glottis
    m = tube_model(0.3, "set2", glottis={"p_sub": 900, "k11": 700.0})
    assert m.glottis == replace(stiff, p_sub=900.0, k11=700.0)
    assert (m.parameters.p_sub, m.parameters.k11) == (900.0, 700.0)
    assert m.parameters.A_o == tube_model(0.3, "set2").parameters.A_o  # still the tube's
    assert tube_model(0.3, "set2").glottis is stiff
    assert tube_model(0.3, "set2", glottis={}).glottis is stiff
    in_p_sub = tube_family_maker("set2", "p_sub", 0.3, glottis={"g": 3e-4})
    assert in_p_sub(1700.0).glottis == replace(stiff, g=3e-4, p_sub=1700.0)
    in_length = tube_family_maker("set1", glottis={"k_H": 700})
    assert in_length(0.4).glottis == replace(TUBE_SETS["set1"].glottis, k_H=700.0)
    assert in_length(0.4).geometry.length == pytest.approx(0.4)


@pytest.mark.parametrize("glottis,words", [
    ({"bogus": 1.0, "p_sub": 900}, ["unknown glottis parameter(s) ['bogus']", "known:", "k11"]),
    ({"p_sub": -1.0}, ["p_sub = -1", "non-physical", ">= 0"]),
    ({"p_sub": 6000.0}, ["p_sub = 6000 Pa", "physiological bound 5000 Pa"]),
    ({"g": 0.05}, ["g = 0.05 m must be below H0"]),
    ({"k11": "stiff"}, ["k11 = 'stiff' is not a number"]),
    ({"A_o": 1e-4, "C_VT": 0.0}, ["A_o, C_VT cannot be fixed", "the tube sets them"]),
])
def test_bad_glottis_overrides_are_refused_before_any_work(tmp_path, glottis, words):
    """Unknown names (with the known ones), the parameters the tube sets, and values the
    glottis refuses: a ParameterError naming them, before anything runs or is written."""
    from casvoice.errors import ParameterError
    from casvoice.experiments.straight_tube import continue_tube_orbits

    store = tmp_path / "s.jsonl"
    for run_it in (lambda: straight_tube_sweep("set2", [0.3], store, glottis=glottis),
                   lambda: tube_point(0.3, "set2", glottis=glottis),
                   lambda: continue_tube_orbits("set2", 0.3, 0.29, glottis=glottis)):
        with pytest.raises(ParameterError) as exc:
            run_it()
        for w in words:
            assert w in str(exc.value), (w, str(exc.value))
    assert not store.exists()


def test_a_continuation_parameter_fixed_by_the_overrides_is_refused():
    from casvoice.errors import ParameterError
    from casvoice.experiments.straight_tube import tube_family_maker

    with pytest.raises(ParameterError, match=r"p_sub is the continuation parameter.*p_sub = 900"):
        tube_family_maker("set2", "p_sub", 0.3, glottis={"p_sub": 900, "g": 3e-4})
    tube_family_maker("set2", "g", 0.3, glottis={"p_sub": 900})  # another one: taken
    # what the tube's geometry sets: a continuation in it would not change the model
    for name in ("A_o", "A_m", "C_iner", "C_VT"):
        with pytest.raises(ParameterError, match="set by the tube's geometry"):
            tube_family_maker("set2", name, 0.3)


#: The header of a sweep store as the release before the glottis overrides wrote it
#: (``straight_tube_sweep("set2", [0.3], store, duration=0.05)``): files like it resume.
OLD_SWEEP_HEADER = (
    '{"format": "casvoice-sweep/1", "meta": {"experiment": "straight_tube", "set_name": '
    '"set2", "duration": 0.05, "dt": 2e-05, "scheme": "accurate", "n_elements": 100, '
    '"feedback": true, "mouth_area": 3.5e-05, "inlet_length": 0.006}}\n')


def test_the_overrides_are_in_the_sweeps_header_only_when_given(tmp_path):
    """Without overrides the header is the old one, byte for byte; with them it records
    them, a rerun with the same ones resumes (in any order), and with other ones or none
    the file is refused and left as it was."""
    from casvoice.errors import DataFileError

    plain, fixed = tmp_path / "plain.jsonl", tmp_path / "fixed.jsonl"
    short = {"duration": 0.05, "workers": 1}
    straight_tube_sweep("set2", [0.3], plain, **short, glottis={})
    assert plain.read_text().splitlines(keepends=True)[0] == OLD_SWEEP_HEADER
    first = straight_tube_sweep("set2", [0.3], fixed, **short, glottis={"p_sub": 1500,
                                                                         "k_H": 700})
    header = json.loads(fixed.read_text().splitlines()[0])["meta"]
    assert header["glottis"] == {"k_H": 700.0, "p_sub": 1500.0}
    assert {k: v for k, v in header.items() if k != "glottis"} == \
        json.loads(OLD_SWEEP_HEADER)["meta"]
    before = fixed.read_bytes()
    again = straight_tube_sweep("set2", [0.3], fixed, **short,
                                glottis={"k_H": 700.0, "p_sub": 1500.0})
    assert again.computed == 0 and fixed.read_bytes() == before
    assert again.points[0].result == first.points[0].result
    for other in ({"p_sub": 1600, "k_H": 700}, {"p_sub": 1500}, None):
        with pytest.raises(DataFileError, match="different sweep"):
            straight_tube_sweep("set2", [0.3], fixed, **short, glottis=other)
        assert fixed.read_bytes() == before
    with pytest.raises(DataFileError, match="different sweep"):  # and the plain file the same
        straight_tube_sweep("set2", [0.3], plain, **short, glottis={"p_sub": 1800})


def test_sweep_set_fixes_a_parameter_of_the_cases_glottis(capsys, tmp_path):
    """``sweep --case set1 --set p_sub=1200``: the tube's glottis is the case's at 1200 Pa.
    Its F0 without feedback (the glottis engine with the tube's lumped constants) is that of
    the glottis built here with p_sub = 1200, and above the case's own (800 Pa), as the
    glottis' F0 rises with p_sub. The JSON reports the override, the header records it, the
    same command resumes, the command without it is refused."""
    from dataclasses import replace

    from casvoice.analysis.metrics import pulse_metrics
    from casvoice.coupled_model import CoupledModel

    store = tmp_path / "s.jsonl"
    argv = ["sweep", "--case", "set1", "--lengths", "0.2", "--duration", "0.3", "--workers",
            "1", "--out", str(store), "--json", "--set", "p_sub=1200"]
    code, out, err = run(capsys, *argv)
    assert code == 0 and "note" not in err
    res = json.loads(out)
    assert res["set_params"] == {"p_sub": 1200.0} and res["case"] == "set1"

    def feed_forward_f0(glottis):
        m = CoupledModel(glottis=glottis, geometry=expansion(0.2))
        g = simulate(m.parameters, duration=0.3, scheme="accurate", x0=m.initial_state)
        return pulse_metrics(g, skip=0.15).f0_hz

    own = TUBE_SETS["set1"].glottis
    raised = feed_forward_f0(replace(own, p_sub=1200.0))
    assert res["points"][0]["f0_feedforward_hz"] == pytest.approx(raised, rel=1e-9)
    assert raised > feed_forward_f0(own) + 2  # 800 -> 1200 Pa: F0 up by ~5 Hz
    assert json.loads(store.read_text().splitlines()[0])["meta"]["glottis"] == {"p_sub": 1200.0}
    code, out, _ = run(capsys, *argv)
    assert code == 0 and json.loads(out)["computed"] == 0
    before = store.read_bytes()
    code, out, err = run(capsys, *argv[:-2])  # without --set: another sweep, refused
    assert code == 2 and "different sweep" in err and store.read_bytes() == before


def test_models_of_one_tube_share_its_f1_and_another_tube_has_its_own(monkeypatch):
    """A map's row builds a model of one tube at every point: F1 (the step check's) is
    solved once for the tube's arrays, and each tube's is its own (the quarter-wave order)."""
    import casvoice.coupled_model as cm
    from casvoice.experiments.straight_tube import tube_model

    calls = []
    real = cm.dirichlet
    monkeypatch.setattr(cm, "dirichlet", lambda *a: calls.append(1) or real(*a))
    monkeypatch.setattr(cm, "_F1_BY_TRACT", {})
    a, b = (tube_model(0.2337, glottis={"p_sub": p}) for p in (900.0, 1300.0))
    assert a.tract_f1_hz() == b.tract_f1_hz() and len(calls) == 1
    longer = tube_model(0.4674).tract_f1_hz()
    assert len(calls) == 2 and a.tract_f1_hz() / longer == pytest.approx(2, rel=0.1)
    assert a.tract_f1_hz() == pytest.approx(formants(expansion(0.2337), 100, count=1)[0],
                                            rel=1e-9)
