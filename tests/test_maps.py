"""Regime maps over two parameters (casvoice.experiments.regime_map, `casvoice map`)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from casvoice.cli import main
from casvoice.continuation import periodic_orbit
from casvoice.continuation.sections import LevelSection, find_orbit, section_map
from casvoice.errors import CasvoiceError, DataFileError, ParameterError
from casvoice.experiments import regime_map as rm
from casvoice.parameters import GlottisParameters

# short runs: the glottis alone settles within 0.1 s; 20 crossings are summed all the same
FAST = {"transient": 0.1, "window": 0.05}
X = rm.Axis("p_sub", 60.0, 800.0, 3)  # 60 Pa: below the onset (steady)
Y = rm.Axis("Q", 0.9, 1.1, 3)
GLOTTIS = rm.MapModel(preset="glottis")


@pytest.fixture(scope="module")
def glottis_map(tmp_path_factory):
    store = tmp_path_factory.mktemp("map") / "m.jsonl"
    return rm.regime_map(GLOTTIS, X, Y, store, workers=1, **FAST), store


# ---- the grid ----------------------------------------------------------------------------
def test_axis_parses_name_start_stop_count():
    a = rm.Axis.parse("p_sub=1000:2600:5", "--x")
    assert (a.name, a.start, a.stop, a.count, a.unit) == ("p_sub", 1000.0, 2600.0, 5, "Pa")
    np.testing.assert_allclose(a.values(), [1000, 1400, 1800, 2200, 2600])
    assert rm.Axis.parse("length=0.18:0.45").count == 50  # the default grid
    assert rm.Axis.parse("F1=300:500:2").unit == "Hz"


@pytest.mark.parametrize("text, words", [
    ("p_sub:1000:2600:5", ["--x", "NAME=START:STOP:COUNT"]),
    ("p_sub=a:2600:5", ["--x", "numbers"]),
    ("p_sub=1000:2600:0", ["COUNT", "[1, 1000]"]),
    ("p_sub=1000:inf:5", ["STOP", "finite", "Pa"]),
    ("k99=1:2:3", ["unknown map axis", "k99", "mass_ratio"]),
])
def test_axis_errors_name_the_option_and_the_fix(text, words):
    with pytest.raises(ParameterError) as err:
        rm.Axis.parse(text, "--x")
    assert all(w in str(err.value) for w in words), str(err.value)


def test_grid_is_checked_against_the_model_before_work():
    with pytest.raises(ParameterError, match="both axes are p_sub"):
        rm.check_map(GLOTTIS, X, rm.Axis("p_sub", 1, 2, 2))
    with pytest.raises(ParameterError, match="straight tube"):
        rm.check_map(GLOTTIS, X, rm.Axis("length", 0.2, 0.3, 2))
    with pytest.raises(ParameterError, match="needs the tube length"):
        rm.check_map(rm.MapModel(case="set2"), X, Y)
    with pytest.raises(ParameterError, match="set by the tube's geometry"):
        rm.check_map(rm.MapModel(case="set2"), rm.Axis("A_o", 1e-5, 2e-5, 2),
                     rm.Axis("length", 0.2, 0.3, 2))
    # g reaches H0 = 11.2 mm at the corner: named, with the corner
    with pytest.raises(ParameterError, match=r"corner p_sub = 60 Pa, g = 0.02 m.*H0"):
        rm.check_map(GLOTTIS, X, rm.Axis("g", 1e-4, 0.02, 3))
    with pytest.raises(ParameterError, match="is an axis and --set fixes"):
        rm.check_map(rm.MapModel(fixed={"Q": 1.2}), X, Y)
    with pytest.raises(ParameterError, match=r"--set k99=1(\.0)?: unknown map axis"):
        rm.MapModel(fixed={"k99": 1.0})
    with pytest.raises(ParameterError, match="one model"):
        rm.MapModel(case="set2", preset="glottis")


def test_neighbour_seeds_are_grid_neighbours():
    """Each point from its left neighbour, a row's first point from the row below's."""
    x, y = rm.Axis("p_sub", 1, 3, 3), rm.Axis("Q", 1, 2, 2)
    pts = [(p["x"], p["y"]) for p in rm.grid_points(x, y)]
    assert pts == [(1, 1), (2, 1), (3, 1), (1, 2), (2, 2), (3, 2)]
    seeds = rm.grid_seeds(x, y)
    assert seeds == [None, 0, 1, 0, 3, 4]
    for k, j in enumerate(seeds):
        if j is not None:  # one grid step apart
            assert abs(pts[k][0] - pts[j][0]) + abs(pts[k][1] - pts[j][1]) == 1


# ---- the asymmetry axes --------------------------------------------------------------------
def test_q_and_mass_ratio_of_one_are_the_symmetric_model():
    p = GlottisParameters()
    assert rm.asymmetric(p, Q=1.0, mass_ratio=1.0) == p
    assert GLOTTIS.build({"p_sub": 900.0, "Q": 1.0}) == p.with_(p_sub=900.0)
    assert GLOTTIS.build({"p_sub": 900.0, "mass_ratio": 1.0}) == p.with_(p_sub=900.0)
    # the straight tube's glottis too (set2's is symmetric)
    tube = rm.MapModel(case="set2", fixed={"length": 0.3})
    assert tube.build({"Q": 1.0, "p_sub": 1800.0}).glottis == tube.build(
        {"p_sub": 1800.0}).glottis


def test_q_scales_fold_two_frequencies_by_q():
    p = GlottisParameters()
    a = rm.asymmetric(p, Q=1.5)
    for j in (1, 2):  # sqrt(k/m): fold 2's natural frequencies scale by Q, fold 1's stay
        assert math.sqrt(getattr(a, f"k2{j}") / getattr(a, f"m2{j}")) == pytest.approx(
            1.5 * math.sqrt(getattr(p, f"k2{j}") / getattr(p, f"m2{j}")), rel=1e-12)
    assert a.m23 == pytest.approx(p.m23 / 1.5)
    assert (a.m11, a.m12, a.m13, a.k11, a.k12) == (p.m11, p.m12, p.m13, p.k11, p.k12)
    r = rm.asymmetric(p, mass_ratio=1.2)
    assert (r.m21, r.m22, r.m23) == pytest.approx((1.2 * p.m11, 1.2 * p.m12, 1.2 * p.m13))
    with pytest.raises(ParameterError, match="Q = 0 .*positive ratio"):
        rm.asymmetric(p, Q=0.0)


# ---- a 3 x 3 map of the glottis alone --------------------------------------------------
def test_map_points_regimes_and_lyapunov_signs(glottis_map):
    res, _ = glottis_map
    assert res.computed == 9 and not res.failed and len(res.points) == 9
    for r in res.points:
        assert r["regime"] in rm.MAP_REGIMES
        if r["x"] == 60.0:  # below the onset
            assert r["regime"] == "steady" and r["lyapunov"] is None
            assert r["f0_hz"] is None and r["lyapunov_note"].startswith("steady")
        else:  # a stable periodic orbit: contracting, so never chaotic
            assert r["regime"] in ("periodic", "periodic-no-closure"), r
            assert r["lyapunov"] < -r["lyapunov_spread"] < 0
            assert r["lyapunov_crossings"] >= rm.MIN_PERIODS
            assert r["periods"] >= rm.MIN_PERIODS
            assert r["orbit_period_s"] == pytest.approx(1 / r["f0_hz"], rel=1e-3)


def test_q_one_point_equals_the_symmetric_model(glottis_map):
    res, _ = glottis_map
    row = next(r for r in res.points if r["x"] == 800.0 and r["y"] == 1.0)
    sym = rm.map_point(800.0, 0.1, model=GLOTTIS.to_json(), axes=["p_sub", "b11"], **FAST)
    for k in ("f0_hz", "open_quotient", "lyapunov", "regime", "min_dW1"):
        assert row[k] == sym[k], k


def test_lyapunov_is_the_largest_floquet_multiplier_per_period(glottis_map):
    """On a stable periodic orbit λ = log|λ1|/T, λ1 the largest Floquet multiplier: Newton's
    orbit on the same level section gives it by the eigenvalues of its monodromy (an
    independent path: no tangent vector, no sum of logs)."""
    res, _ = glottis_map
    r = next(r for r in res.points if r["x"] == 800.0 and r["y"] == 1.0)
    p = GlottisParameters(p_sub=800.0)
    orb = periodic_orbit(p)  # the opening section, from its own settling run
    sec = LevelSection(r["section_level_m"])
    x0 = section_map(sec, _on_level(p, r["section_level_m"]), p).x1

    def fn(x):
        m = section_map(sec, x, p)
        return m.x1, m.jac_x, m

    fix = find_orbit(fn, x0, tol=1e-11, max_iter=20)
    truth = math.log(abs(fix.multipliers[0])) / fix.value.period
    assert r["lyapunov"] == pytest.approx(truth, rel=1e-6)
    # the opening section's multipliers: the same orbit, but the fixed step grid sits
    # otherwise on it (measured 0.5 % apart at dt = 2e-5 s, 0.2 % at 1e-5 s)
    assert r["lyapunov"] == pytest.approx(math.log(abs(orb.multipliers[0])) / orb.period,
                                          rel=0.01)


def _on_level(p, level):
    from casvoice.continuation.level_section import state_on_level
    from casvoice.engines import simulate

    sim = simulate(p, duration=0.3, scheme="accurate")
    return state_on_level(sim, level, 0.15)


def test_map_regime_uses_the_exponent_for_irregular_signals():
    assert rm.map_regime("irregular", 50.0, 5.0) == "chaotic"
    assert rm.map_regime("irregular", 2.0, 5.0) == "quasi-periodic"
    assert rm.map_regime("quasi-periodic", -40.0, 5.0) == "irregular"
    assert rm.map_regime("quasi-periodic", 40.0, 5.0) == "chaotic"
    # a repeating signal with a positive exponent: a thin chaotic band, not an orbit
    assert rm.map_regime("periodic", 40.0, 5.0) == "chaotic"
    assert rm.map_regime("period-k", 40.0, 5.0) == "chaotic"
    assert rm.map_regime("period-k", -40.0, 5.0) == "period-k"
    assert rm.map_regime("periodic", 2.0, 5.0) == "periodic"  # within its spread: trusted
    assert rm.map_regime("steady", None, None) == "steady"
    assert rm.map_regime("irregular", None, None) == "irregular"


# ---- the store -------------------------------------------------------------------------------
def _lines(path):
    return path.read_text().splitlines()


def test_resumed_map_equals_the_uninterrupted_one(glottis_map, tmp_path):
    res, store = glottis_map
    part = tmp_path / "part.jsonl"
    part.write_text("\n".join(_lines(store)[:5]) + "\n")  # the header and 4 points
    again = rm.regime_map(GLOTTIS, X, Y, part, workers=1, **FAST)
    assert again.computed == 5
    assert again.points == res.points


def test_another_grid_or_seeding_is_refused(glottis_map):
    _, store = glottis_map
    before = store.read_bytes()
    with pytest.raises(DataFileError, match="different sweep"):
        rm.regime_map(GLOTTIS, X, rm.Axis("Q", 0.9, 1.1, 4), store, workers=1, **FAST)
    with pytest.raises(DataFileError, match="different sweep"):
        rm.regime_map(GLOTTIS, X, Y, store, start_from="neighbour", **FAST)
    assert store.read_bytes() == before
    header = json.loads(_lines(store)[0])["meta"]
    assert header["x"]["name"] == "p_sub" and header["start_from"] == "independent"
    assert header["model"]["preset"] == "glottis"


def test_a_failed_point_is_recorded_and_the_map_goes_on(tmp_path, monkeypatch):
    real = rm.simulate

    def flaky(model, *a, **k):
        if model.p_sub == 700.0:
            raise CasvoiceError("diverged (test)")
        return real(model, *a, **k)

    monkeypatch.setattr(rm, "simulate", flaky)
    store = tmp_path / "f.jsonl"
    x = rm.Axis("p_sub", 700.0, 800.0, 2)
    y = rm.Axis("Q", 1.0, 1.0, 1)
    res = rm.regime_map(GLOTTIS, x, y, store, workers=1, **FAST)
    assert [p.point["x"] for p in res.failed] == [700.0]
    assert res.failed[0].error == {"type": "CasvoiceError", "message": "diverged (test)"}
    assert [r["x"] for r in res.points] == [800.0]
    recs = [json.loads(s) for s in _lines(store)[1:]]
    assert sorted(r["status"] for r in recs) == ["failed", "ok"]
    assert rm.regime_map(GLOTTIS, x, y, store, workers=1, **FAST).computed == 0


def test_neighbour_seeded_map_resumes_to_the_same_chain(tmp_path):
    x, y = rm.Axis("p_sub", 800.0, 900.0, 2), rm.Axis("Q", 1.0, 1.05, 2)
    full = rm.regime_map(GLOTTIS, x, y, tmp_path / "n.jsonl", start_from="neighbour", **FAST)
    assert full.meta["start_from"] == "neighbour" and len(full.points) == 4
    part = tmp_path / "p.jsonl"
    part.write_text("\n".join(_lines(tmp_path / "n.jsonl")[:3]) + "\n")
    again = rm.regime_map(GLOTTIS, x, y, part, start_from="neighbour", **FAST)
    assert again.computed == 2 and again.points == full.points


# ---- the command line ------------------------------------------------------------------------
def test_cli_unwritable_out_is_refused_before_any_work(monkeypatch, capsys):
    monkeypatch.setattr(rm, "regime_map", lambda *a, **k: pytest.fail("computed"))
    status = main(["map", "--x", "p_sub=700:900:2", "--y", "Q=0.9:1.1:2",
                   "--out", "/proc/casvoice-map.jsonl", "--json"])
    assert status == 2
    err = capsys.readouterr()
    assert "--out" in err.err and err.out == ""


def test_cli_bad_axis_exits_2(capsys):
    assert main(["map", "--x", "p_sub=700:900", "--y", "nope=1:2:2"]) == 2
    assert "unknown map axis 'nope'" in capsys.readouterr().err
    assert main(["map", "--x", "p_sub=700:900:2", "--y", "Q=1:2:2", "--no-feedback"]) == 2
    assert "--no-feedback needs a coupled model" in capsys.readouterr().err


def test_cli_json_and_plot_from_the_store(glottis_map, tmp_path, capsys):
    res, store = glottis_map
    plot = tmp_path / "map.png"
    status = main(["map", "--preset", "glottis", "--x", "p_sub=60:800:3", "--y",
                   "Q=0.9:1.1:3", "--transient", "0.1", "--window", "0.05", "--workers", "1",
                   "--out", str(store), "--plot", str(plot), "--json"])
    assert status == 0
    out = json.loads(capsys.readouterr().out)
    assert out["computed"] == 0 and out["failed"] == [] and out["plot"] == str(plot)
    assert plot.read_bytes()[:4] == b"\x89PNG"
    keys = {"x", "y", "regime", "regime_k", "f0_hz", "closes", "lyapunov", "orbit_period_s",
            "lyapunov_spread", "open_quotient"}
    assert all(keys <= set(p) for p in out["points"])
    assert [(p["x"], p["y"], p["f0_hz"]) for p in out["points"]] == [
        (r["x"], r["y"], r["f0_hz"]) for r in res.points]


# ---- coupled -----------------------------------------------------------------------------------
@pytest.mark.slow
def test_coupled_point_lyapunov_matches_the_coupled_orbit():
    """set2 on a 0.30 m tube with feedback: λ of the map point (the compiled tangent run)
    against log|λ1|/T of the coupled orbit's multipliers (Newton on a level section, the
    structured monodromy's eigenvalues: no tangent run)."""
    from casvoice.continuation import coupled_orbit

    r = rm.map_point(1800.0, 0.30, model=rm.MapModel(case="set2").to_json(),
                     axes=["p_sub", "length"], periods=40)
    assert r["regime"] == "periodic" and r["F1"] == pytest.approx(291.4, abs=1)
    assert r["lyapunov_method"] == "tangent" and r["section_level_m"] is None
    m = rm.MapModel(case="set2").build({"p_sub": 1800.0, "length": 0.30})
    orb = coupled_orbit(m)
    truth = math.log(abs(orb.multipliers[0])) / orb.period
    # The tract's modes give several multipliers of nearly one modulus (0.7885, 0.7881 and
    # below), between which one tangent vector beats: the estimate converges as 1/n
    # (tests/test_tangent.py), measured −72.5 1/s at 40 periods against −69.4.
    assert r["lyapunov"] < -r["lyapunov_spread"] < 0
    assert r["lyapunov"] == pytest.approx(truth, rel=0.08)


def test_coupled_point_without_its_tangent_still_has_its_regime(monkeypatch):
    """Where the tangent run fails (a non-finite tangent), the point runs a plain window: its
    regime and F0 are those of the window the tangent run gives, λ is missing and said why."""
    model = rm.MapModel(case="set2").to_json()
    args = dict(model=model, axes=["p_sub", "length"], transient=0.2)
    with_lambda = rm.map_point(1800.0, 0.30, **args)

    def fails(*a, **k):
        raise CasvoiceError("the tangent vector became nan near t = 0.2 s")

    monkeypatch.setattr(rm, "tangent_window", fails)
    plain = rm.map_point(1800.0, 0.30, **args)
    assert plain["lyapunov"] is None and "tangent vector became nan" in plain["lyapunov_note"]
    assert plain["regime"] == with_lambda["regime"] == "periodic"
    assert plain["f0_hz"] == pytest.approx(with_lambda["f0_hz"], rel=1e-4)
    assert plain["open_quotient"] == pytest.approx(with_lambda["open_quotient"], abs=2e-3)


def test_the_glottis_alone_is_chaotic_at_high_pressure():
    """The README's and docs/maps.md's claim: the glottis alone (no tract) is chaotic above
    about 2300 Pa and periodic below. λ > 0 beyond its spread is a property of the attractor,
    not of one trajectory (which differs between machines once chaotic)."""
    model = rm.MapModel(preset="glottis", glottis_only=True).to_json()
    axes = ["p_sub", "mass_ratio"]
    low = rm.map_point(1500.0, 1.0, model=model, axes=axes)
    assert low["regime"] == "periodic" and low["lyapunov"] < -low["lyapunov_spread"] < 0
    for p_sub in (2500.0, 2900.0):
        high = rm.map_point(p_sub, 1.0, model=model, axes=axes)
        assert high["regime"] == "chaotic"
        assert high["lyapunov"] > max(10.0, high["lyapunov_spread"])


def test_a_maps_rows_of_one_tube_take_the_modal_tangent_run():
    """Rows along p_sub keep one tube: their points share its eigenbasis, so their tangent
    runs step the tract in it; rows along the length change the tube at every point (a basis
    each, 24-39 ms), and the glottis alone has no tract."""
    x, y = rm.Axis("p_sub", 1000.0, 2600.0, 3), rm.Axis("length", 0.18, 0.45, 3)
    assert rm.rows_share_tract(rm.MapModel(case="set2"), x, y)
    assert not rm.rows_share_tract(rm.MapModel(case="set2"), y, x)
    assert not rm.rows_share_tract(rm.MapModel(case="set2", glottis_only=True), x, y)
