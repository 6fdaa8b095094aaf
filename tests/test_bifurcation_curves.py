"""Bifurcation curves in two parameters (casvoice.continuation.bifurcation_curves,
casvoice.experiments.map_curves, ``casvoice map --curves``): known closed forms on small
maps (fast), and on set 2's coupled model the curves against the one-parameter continuation
at another pressure and against the regions of maps simulated independently (slow)."""

from __future__ import annotations

import numpy as np
import pytest

import casvoice
from casvoice.analysis.oscillation import analyse_oscillation
from casvoice.cli import main
from casvoice.cli.map import CURVE_CHOICES
from casvoice.continuation import continue_branch, map_problem
from casvoice.continuation.bifurcation_curves import (
    CURVE_TYPES,
    CurveError,
    DefiningSystem,
    continue_curve,
)
from casvoice.errors import ParameterError
from casvoice.experiments import regime_map as rm


# ---- closed forms ---------------------------------------------------------------------------
def cusp(x, a, b, jacobian=True):
    """x' = x + a + b x − x³: its fixed points fold where b = 3x², a = −2x³, on the cusp
    27 a² = 4 b³."""
    x0 = x[0]
    return np.array([x0 + a + b * x0 - x0**3]), (np.array([[1 + b - 3 * x0**2]])
                                                  if jacobian else None)


def quadratic(x, a, b, jacobian=True):
    """x' = a − x² + b x: its fixed point's multiplier −2x + b is −1 where
    a = (3 + 2b − b²)/4."""
    x0 = x[0]
    return np.array([a - x0**2 + b * x0]), (np.array([[b - 2 * x0]]) if jacobian else None)


def one_parameter_events(fn, b, x0, a0, a_range):
    """The one-parameter branch of fn in a at fixed b, by the engine (its own test functions:
    the tangent for a fold, the multipliers for a period doubling)."""
    def map_fn(x, mu):
        p, j = fn(x, mu, b)
        h = 1e-6  # ∂P/∂a (exact for the maps linear in a)
        return p, j, (fn(x, mu + h, b, False)[0] - fn(x, mu - h, b, False)[0]) / (2 * h)

    return continue_branch(map_problem(map_fn), np.atleast_1d(x0), a0, ds=0.02, mu_range=a_range,
                           max_steps=500).events


def test_fold_curve_is_the_cusp_and_meets_the_one_parameter_fold():
    (start,) = [e for e in one_parameter_events(cusp, 1.0, -1.2, -1.0, (-1, 1))
                if e.kind == "fold" and e.mu > 0]
    system = DefiningSystem("fold", cusp, 1, (1e-6, 1e-6))
    curve = continue_curve(system, start.point.x, start.mu, 1.0, a_range=(-2, 2),
                           b_range=(0.2, 2.5), ds=0.05, ds_max=0.1, max_steps=200, tol=1e-12,
                           marks=[("b", 2.0)])
    a, b = np.array(curve.points).T
    assert len(a) > 20 and np.ptp(b) > 2.0
    np.testing.assert_allclose(27 * a**2, 4 * b**3, atol=1e-9)  # on the cusp, all along
    assert [s["stopped"] for s in curve.stops] == ["range", "range"]
    assert min(b) == pytest.approx(0.2, abs=1e-9) and max(b) == pytest.approx(2.5, abs=1e-9)
    # at another b the one-parameter branch's fold is the curve's point there
    (mark,) = curve.at("b", 2.0)
    folds = [e.mu for e in one_parameter_events(cusp, 2.0, -2.0, -2.0, (-2, 2))
             if e.kind == "fold"]
    assert min(abs(f - mark[0]) for f in folds) < 1e-9
    assert mark[0] == pytest.approx(2 * (2 / 3) ** 1.5, rel=1e-10)  # a = −2x³, x = −√(b/3)


def test_period_doubling_curve_has_its_closed_form():
    (start,) = [e for e in one_parameter_events(quadratic, 0.0, 0.0, 0.0, (-1, 1))
                if e.kind == "period-doubling"]
    assert start.mu == pytest.approx(0.75, abs=1e-10)
    curve = continue_curve(DefiningSystem("period-doubling", quadratic, 1, (1e-6, 1e-6)),
                           start.point.x, start.mu, 0.0, a_range=(-2, 2), b_range=(-0.5, 0.5),
                           ds=0.05, ds_max=0.1, max_steps=200, tol=1e-12)
    a, b = np.array(curve.points).T
    assert np.ptp(b) == pytest.approx(1.0)
    np.testing.assert_allclose(a, (3 + 2 * b - b**2) / 4, atol=1e-10)
    for x, ab in zip(curve.states, curve.points):  # the multiplier itself is −1 there
        assert quadratic(x, *ab)[1][0, 0] == pytest.approx(-1.0, abs=1e-9)


def test_grazing_curve_follows_its_condition_through_a_turn():
    """A condition g(x) = x² − b on the fixed point x = 2a of x' = x/2 + a: the curve
    b = 4a², which turns back in b at a = 0 (the engine steps through the turn)."""
    def half(x, a, b, jacobian=True):
        return 0.5 * x + a, (0.5 * np.eye(1) if jacobian else None)

    def graze(x, a, b, gradient=True):
        return x[0] ** 2 - b, (np.array([2 * x[0]]) if gradient else None)

    curve = continue_curve(DefiningSystem("grazing", half, 1, (1e-6, 1e-6), grazing=graze),
                           [1.0], 0.5, 1.0, a_range=(-1, 1), b_range=(0, 3), ds=0.05,
                           ds_max=0.1, max_steps=200, tol=1e-12)
    a, b = np.array(curve.points).T
    assert a.min() < -0.8 and a.max() > 0.8  # both arms of the parabola
    np.testing.assert_allclose(b, 4 * a**2, atol=1e-10)


def delayed(x, mu, b, jacobian=True):
    """x' = y, y' = μ y (1 − x) − b² (y − x): the delayed logistic map with a damping that
    leaves its fixed point x = y = 1 − 1/μ where it is. There J = [[0, 1], [b² − (μ − 1),
    1 − b²]], det J = μ − 1 − b²: the complex pair (|tr J| < 2) crosses the unit circle on
    the parabola μ = 2 + b²."""
    x0, y0 = x
    c = b * b
    p = np.array([y0, mu * y0 * (1 - x0) - c * (y0 - x0)])
    j = np.array([[0.0, 1.0], [-mu * y0 + c, mu * (1 - x0) - c]]) if jacobian else None
    return p, j


def test_torus_curve_is_its_parabola_through_its_turn():
    """The torus curve from the one-parameter branch's Neimark–Sacker point at b = 0.6 (μ =
    2.36) follows μ = 2 + b² through its turn in μ at b = 0 and meets the one-parameter
    torus at b = −0.8 (μ = 2.64); the multipliers (numpy's eigenvalues, not the curve's own
    condition) are on the unit circle all along."""
    (start,) = [e for e in one_parameter_events(delayed, 0.6, [1 / 3, 1 / 3], 1.5, (1.5, 3))
                if e.kind == "torus"]
    assert start.mu == pytest.approx(2.36, abs=1e-8)
    curve = continue_curve(DefiningSystem("torus", delayed, 2, (1e-6, 1e-6)), start.point.x,
                           start.mu, 0.6, a_range=(1.5, 3.0), b_range=(-0.9, 0.9), ds=0.05,
                           ds_max=0.1, max_steps=200, tol=1e-12, marks=[("b", -0.8)])
    mu, b = np.array(curve.points).T
    assert [s["stopped"] for s in curve.stops] == ["range", "range"]
    assert b.min() == pytest.approx(-0.9, abs=1e-9) and b.max() == pytest.approx(0.9, abs=1e-9)
    np.testing.assert_allclose(mu, 2 + b**2, atol=1e-10)
    for x, ab in zip(curve.states, curve.points):
        np.testing.assert_allclose(x, 1 - 1 / ab[0], atol=1e-10)  # the fixed point
        np.testing.assert_allclose(np.abs(np.linalg.eigvals(delayed(x, *ab)[1])), 1.0,
                                   atol=1e-9)
    (mark,) = curve.at("b", -0.8)
    (other,) = [e.mu for e in one_parameter_events(delayed, -0.8, [1 / 3, 1 / 3], 1.5, (1.5, 3))
                if e.kind == "torus"]
    assert mark[0] == pytest.approx(other, abs=1e-8) and other == pytest.approx(2.64, abs=1e-8)


def test_the_cli_offers_every_curve_type():
    assert CURVE_CHOICES == CURVE_TYPES


def test_torus_curve_needs_a_complex_pair():
    with pytest.raises(CurveError, match="no complex pair"):
        continue_curve(DefiningSystem("torus", cusp, 1, (1e-6, 1e-6)), [-0.5], 0.3, 1.0)


def test_bad_curves_are_refused_by_name():
    with pytest.raises(ParameterError, match="unknown curve type 'hopf'.*grazing"):
        DefiningSystem("hopf", cusp, 1, (1e-6, 1e-6))
    with pytest.raises(ParameterError, match="grazing function"):
        DefiningSystem("grazing", cusp, 1, (1e-6, 1e-6))
    with pytest.raises(CurveError, match="start b = 3 lies outside"):
        continue_curve(DefiningSystem("fold", cusp, 1, (1e-6, 1e-6)), [-0.5], 0.3, 3.0,
                       b_range=(0, 2))


def test_cli_curves_checked_before_work(capsys):
    """--curves on the glottis alone, and a --curves-at off the axis: exit 2, named."""
    code = main(["map", "--preset", "glottis", "--glottis-only", "--x", "p_sub=300:800:2",
                 "--y", "Q=1:1.1:2", "--curves"])
    assert code == 2 and "needs a coupled model" in capsys.readouterr().err
    code = main(["map", "--case", "set2", "--x", "p_sub=1700:1900:2", "--y",
                 "length=0.186:0.176:2", "--curves", "--curves-at", "2000"])
    err = capsys.readouterr().err
    assert code == 2 and "--curves-at 2000 Pa" in err and "[1700, 1900]" in err
    code = main(["map", "--case", "set2", "--x", "p_sub=1700:1900:2", "--y",
                 "length=0.186:0.176:2", "--curves-at", "1800"])
    assert code == 2 and "need --curves" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["map", "--case", "set2", "--x", "p_sub=1700:1900:2", "--y",
              "length=0.186:0.176:2", "--curves", "--curves-types", "fold,hopf"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "hopf: choose from grazing, fold, period-doubling, torus" in err
    base = ["map", "--case", "set1", "--x", "p_sub=700:900:2", "--y", "length=0.40:0.31:2"]
    assert main([*base, "--curves", "--curves-period", "0"]) == 2
    assert "--curves-period 0" in capsys.readouterr().err
    assert main([*base, "--curves", "--curves-period", "2", "--curves-start", "0.45"]) == 2
    assert "--curves-start 0.45 m" in capsys.readouterr().err
    assert main([*base, "--curves-period", "2"]) == 2
    assert "need --curves" in capsys.readouterr().err
    assert main([*base, "--curves-dt", "1e-5"]) == 2
    assert "need --curves" in capsys.readouterr().err
    for bad in ("0", "-1e-5", "nan", "1"):
        assert main([*base, "--curves", f"--curves-dt={bad}"]) == 2
        assert "--curves-dt" in capsys.readouterr().err


def test_cycle_extremes_give_the_band_every_cycle_spans():
    """A period-2 signal, a deep cycle (2 → −1 → 2) and a shallow one (2 → 1.5 → 2) in
    turn: cut at its upward crossings of 1.7 every cycle falls to 1.5 and rises to 2, the
    band where a period-2 section's level and re-arm must lie; a period-1 signal's band is
    its whole range."""
    from casvoice.continuation.coupled_orbits import cycle_extremes

    t = np.linspace(0.0, 10.0, 20001)[:-1]  # ten repeats of two cycles, each max to max
    c = np.cos(2 * np.pi * t)
    deep, shallow = 0.5 + 1.5 * c, 1.75 + 0.25 * c
    d = np.where((t // 1.0) % 2 == 0, deep, shallow)
    assert cycle_extremes(d, 1.7) == pytest.approx((1.5, 2.0), abs=1e-6)
    assert cycle_extremes(deep, 1.7) == pytest.approx((-1.0, 2.0), abs=1e-6)


# ---- set 2's coupled model ------------------------------------------------------------------
X = rm.Axis("p_sub", 1700.0, 1900.0, 3)
SET2 = rm.MapModel(case="set2")


@pytest.fixture(scope="module")
def set2_curves():
    """The branch in the length at 1800 Pa down to its fold, and the grazing and fold curves
    from its two events across p_sub 1700–1900 Pa, each located at 1850 Pa too."""
    from casvoice.experiments.map_curves import bounding_curves

    # (the branch's own value and a repeat among the marks: each is located once)
    return bounding_curves(SET2, X, rm.Axis("length", 0.186, 0.174, 5), at=1800.0,
                           stop_after="fold",
                           marks=[("p_sub", 1850.0), ("p_sub", 1800.0), ("p_sub", 1850.0)])


def _crosses_the_map(curve):
    assert [s["stopped"] for s in curve.stops] == ["range", "range"], curve.stops
    p, L = np.array(curve.points).T
    assert p.min() == pytest.approx(1700) and p.max() == pytest.approx(1900)
    assert np.all(np.diff(L[np.argsort(p)]) < 0)  # shorter tubes at higher pressure


def _one_parameter_events(p_sub, stop):
    """The one-parameter continuation in the length at ``p_sub`` (Pa), from 0.186 m to its
    first event of type ``stop``: {type: the event, of each type the first}."""
    from casvoice.experiments.straight_tube import continue_tube_orbits

    br, _ = continue_tube_orbits("set2", 0.186, 0.17, glottis={"p_sub": p_sub},
                                 on_point=lambda pt, fam: pt.label != stop, max_steps=40)
    events = {}
    for e in br.events:
        events.setdefault(e.kind, e)
    return events


def _meets_the_one_parameter_event(curve, stop="fold"):
    """At p_sub = 1850 Pa (not where the curves started) the one-parameter continuation in
    the length locates its grazing and fold (and, past the fold, on the way back up, its
    torus): the curve passes through them to 1e-4."""
    events = _one_parameter_events(1850.0, stop)
    (at,) = curve.at("p_sub", 1850.0)  # the curve's point there, located on it
    assert at[1] == pytest.approx(events[curve.type].mu, rel=1e-4), curve.type
    return events[curve.type]


def _curve(curves, kind):
    kinds = [c.type for c in curves.curves]
    assert kinds == ["grazing", "fold"], (kinds, curves.failed)
    return curves.curves[kinds.index(kind)]


@pytest.mark.slow
def test_set2_fold_curve_crosses_the_map(set2_curves):
    curve = _curve(set2_curves, "fold")
    _crosses_the_map(curve)
    assert [len(curve.at("p_sub", v)) for v in (1800.0, 1850.0)] == [1, 1]


@pytest.mark.slow
def test_set2_grazing_curve_crosses_the_map(set2_curves):
    _crosses_the_map(_curve(set2_curves, "grazing"))


@pytest.mark.slow
def test_set2_fold_curve_meets_the_one_parameter_fold_at_another_pressure(set2_curves):
    _meets_the_one_parameter_event(_curve(set2_curves, "fold"))


@pytest.mark.slow
def test_set2_grazing_curve_meets_the_one_parameter_grazing_at_another_pressure(set2_curves):
    _meets_the_one_parameter_event(_curve(set2_curves, "grazing"))


@pytest.fixture(scope="module")
def set2_torus():
    """The branch in the length at 1800 Pa down to its fold and back up its unstable side to
    its torus (Neimark–Sacker), and the torus curve from there across p_sub 1700–1900 Pa,
    located at 1850 Pa too."""
    from casvoice.experiments.map_curves import bounding_curves

    return bounding_curves(SET2, X, rm.Axis("length", 0.186, 0.174, 5), at=1800.0,
                           types=("torus",), stop_after="torus", marks=[("p_sub", 1850.0)])


@pytest.mark.slow
def test_set2_torus_curve_crosses_the_map_and_meets_the_one_parameter_torus(set2_torus):
    """The torus curve leaves the map on both sides (at 1900 Pa, and at the longest tube,
    0.186 m, near 1720 Pa), shorter tubes at higher pressure, and at 1850 Pa passes through
    the torus the one-parameter continuation locates there (by its own test function on the
    multipliers, not the curve's condition), to 1e-4. There the pair is on the unit circle
    at about 135°, and a real multiplier is above 1: the torus of the orbit the fold made
    unstable, which a simulated map cannot show (docs/maps.md)."""
    kinds = [c.type for c in set2_torus.curves]
    assert kinds == ["torus"], (kinds, set2_torus.failed, set2_torus.branch_message)
    (curve,) = set2_torus.curves
    assert [s["stopped"] for s in curve.stops] == ["range", "range"], curve.stops
    p, L = np.array(curve.points).T
    assert p.max() == pytest.approx(1900) and L.max() == pytest.approx(0.186)
    assert np.all(np.diff(L[np.argsort(p)]) < 0)
    event = _meets_the_one_parameter_event(curve, stop="torus")
    lam = np.asarray(event.point.multipliers)
    pair = lam[np.argsort(np.abs(np.abs(lam) - 1))[:2]]
    np.testing.assert_allclose(np.abs(pair), 1.0, atol=1e-6)
    assert np.all(np.abs(pair.imag) > 0.5) and np.all(pair.real < 0)
    assert np.any((np.abs(lam.imag) < 1e-9) & (lam.real > 1.0))  # the unstable side


@pytest.mark.slow
def test_set1_period_doubling_curve_meets_the_one_parameter_period_doubling():
    """Set 1's branch in the length at 800 Pa from 0.40 m, past its fold at 0.3894 m (an
    unstable orbit there), has a period doubling near 0.397 m (docs/maps.md: it bounds no
    region of a simulated map). The period-doubling curve from there crosses p_sub 750–900 Pa (shorter
    tubes at higher pressure: the top edge, 0.40 m, near 790 Pa, and 900 Pa) and at 850 Pa
    passes through the period doubling the one-parameter continuation there locates (by the
    engine's multiplier test, where a real multiplier crosses −1), to 1e-4."""
    from casvoice.experiments.map_curves import bounding_curves
    from casvoice.experiments.straight_tube import continue_tube_orbits

    out = bounding_curves(rm.MapModel(case="set1"), rm.Axis("p_sub", 750.0, 900.0, 4),
                          rm.Axis("length", 0.40, 0.31, 10), at=800.0,
                          types=("period-doubling",), stop_after="period-doubling",
                          marks=[("p_sub", 850.0)])
    assert [c.type for c in out.curves] == ["period-doubling"], (out.failed, out.events)
    (curve,) = out.curves
    assert [s["stopped"] for s in curve.stops] == ["range", "range"], curve.stops
    p, L = np.array(curve.points).T
    assert p.max() == pytest.approx(900) and L.max() == pytest.approx(0.40)
    assert np.all(np.diff(L[np.argsort(p)]) < 0)
    br, _ = continue_tube_orbits("set1", 0.40, 0.31, glottis={"p_sub": 850.0}, max_steps=40,
                                 on_point=lambda pt, fam: pt.label != "period-doubling")
    (pd,) = [e for e in br.events if e.kind == "period-doubling"]
    lam = np.asarray(pd.point.multipliers)
    assert np.min(np.abs(lam + 1)) < 1e-6  # a real multiplier at −1 there
    (at,) = curve.at("p_sub", 850.0)
    assert at[1] == pytest.approx(pd.mu, rel=1e-4)


@pytest.mark.slow
def test_set1_period2_branch_is_born_at_the_period1_doubling():
    """Set 1's period-2 orbit at 800 Pa (a closing and a non-closing cycle in turn),
    continued as a fixed point of P∘P from 0.35 m towards longer tubes, stays stable up to a
    torus (its complex pair leaves the unit circle) and ends where it merges into the
    period-1 orbit: at the period doubling that the period-1 branch, continued from 0.40 m
    with P, locates (to 1e-4). Below the torus a long simulation from the default state
    settles on it: period-2, at the cycle rate Newton's orbit gives (to 1e-3)."""
    from casvoice.continuation.coupled_branch import continue_coupled_orbits
    from casvoice.experiments.straight_tube import continue_tube_orbits, tube_model

    # (past its fold at 0.3894 m, on its unstable part, as in the test above)
    one, _ = continue_tube_orbits("set1", 0.40, 0.31, glottis={"p_sub": 800.0}, max_steps=40,
                                  on_point=lambda pt, fam: pt.label != "period-doubling")
    (pd,) = [e for e in one.events if e.kind == "period-doubling"]
    seen = {}

    def record(pt, fam):  # the regular points (at a located grazing the map has a kink)
        if pt.label is None:
            m = fam.map(pt.x, pt.mu, False)
            seen[round(pt.mu, 6)] = (m.period, [p.period for p in m.passes], pt.multipliers)

    two, _ = continue_coupled_orbits(lambda L: tube_model(L, "set1"), 0.35, 0.40, returns=2,
                                     on_point=record)
    assert two.stopped == "event" and "merged" in two.message, two.message
    assert two.end_mu == pytest.approx(pd.mu, rel=1e-4)
    (torus,) = [e for e in two.events if e.kind == "torus"]
    stable = {L: np.max(np.abs(lam)) < 1 for L, (_, _, lam) in seen.items()}
    assert all(stable[L] for L in stable if L < torus.mu - 1e-4)
    assert not any(stable[L] for L in stable if L > torus.mu + 1e-4)
    # the simulation, its transient left out (1 s: the pair's modulus is 0.92 at 0.38 m)
    L = max(v for v in seen if v < torus.mu - 0.005)
    period, cycles, _ = seen[L]
    assert min(cycles) < 0.99 * max(cycles)  # two different cycles
    sim = casvoice.simulate(tube_model(L, "set1"), duration=2.0, dt=2e-5)
    osc = analyse_oscillation(sim, skip=1.0)
    assert (osc.regime, osc.k) == ("period-k", 2)
    assert osc.f0_hz == pytest.approx(2 / period, rel=1e-3)


@pytest.mark.slow
def test_set1_period2_grazing_curve_bounds_the_period2_region_of_a_map():
    """The period-2 region's lower edge over p_sub 700–800 Pa: its closing cycle's grazing
    (min ΔW1 = ε of the period-2 orbit, continued from the one-parameter period-2 branch at
    800 Pa) runs within one cell (5 mm) of where an independent map (every point from the
    default state) stops reading period-2, in each column; below it the map's runs settle
    elsewhere (the unlocked oscillation, or irregular)."""
    from casvoice.experiments.map_curves import bounding_curves

    x, y = rm.Axis("p_sub", 700.0, 800.0, 3), rm.Axis("length", 0.36, 0.30, 13)
    out = bounding_curves(rm.MapModel(case="set1"), x, y, at=800.0, returns=2, start=0.35,
                          types=("grazing",))
    lower = [c for c in out.curves if c.start[1] < 0.33]
    assert len(lower) == 1 and lower[0].period == 2, (out.failed, out.events)
    rmap = rm.regime_map(rm.MapModel(case="set1"), x, y)
    assert not rmap.failed
    cell = 0.005
    ps = np.array(lower[0].points)[:, 0]
    for p in x.values():
        column = sorted((r for r in rmap.points if r["x"] == p), key=lambda r: -r["y"])
        two = [r["regime"] == "period-k" and r["regime_k"] == 2 for r in column]
        k = two.index(False)  # the first, from the long tubes, that is not period-2
        assert k > 0 and all(two[:k]), (p, two)
        boundary = 0.5 * (column[k - 1]["y"] + column[k]["y"])
        q = min(max(p, ps.min()), ps.max())  # the map's edge, which the curve ends on
        assert q == pytest.approx(p, rel=1e-6)
        assert abs(_curve_length(lower[0], q) - boundary) <= cell, (p, two, boundary)


@pytest.fixture(scope="module")
def carried_rows():
    """Maps of one row each at 1750 and 1850 Pa: the length from 0.188 down to 0.174 m in
    2 mm cells, each point from its neighbour's end state (``--start-from neighbour``), so
    that the row follows the locked oscillation from the long tubes as far as it exists. (An
    independent map cannot show the fold, and shows the grazing only where its default state
    runs onto the locked orbit: in the bistable strip it lands on the quasi-periodic
    oscillation around 450 Hz instead.)"""
    row = rm.Axis("length", 0.188, 0.174, 8)
    rows = {}
    for p in (1750.0, 1850.0):
        rmap = rm.regime_map(SET2, row, rm.Axis("p_sub", p, p, 1), start_from="neighbour")
        assert not rmap.failed
        rows[p] = sorted(rmap.points, key=lambda r: -r["x"])  # the chain's order
    return rows, 0.002


def _curve_length(curve, p_sub):
    """The curve's length at ``p_sub``, between two of its points (never extrapolated)."""
    p, L = np.array(curve.points).T
    order = np.argsort(p)
    assert p.min() <= p_sub <= p.max(), (curve.type, p.min(), p.max(), p_sub)
    return float(np.interp(p_sub, p[order], L[order]))


@pytest.mark.slow
def test_set2_grazing_curve_bounds_the_closing_region_of_carried_maps(set2_curves,
                                                                       carried_rows):
    """Along the carried rows the folds close down to the grazing curve and not below it:
    the curve lies within one grid cell of the middle of the cell where closure ends."""
    (grazing,) = [c for c in set2_curves.curves if c.type == "grazing"]
    rows, cell = carried_rows
    for p, pts in rows.items():
        closes = [r["closes"] for r in pts]
        k = closes.index(False)  # the first point, from the long tubes, that does not close
        assert k > 0 and all(closes[:k]), (p, closes)
        boundary = 0.5 * (pts[k - 1]["x"] + pts[k]["x"])
        assert abs(_curve_length(grazing, p) - boundary) <= cell, (p, closes, boundary)


@pytest.mark.slow
def test_set2_fold_curve_ends_the_locked_region_of_carried_maps(set2_curves, carried_rows):
    """The carried rows keep the lock onto F1 down to the fold curve and lose it below: F0
    drops (by a factor of about four, onto the unlocked oscillation) within one grid cell of
    the curve's length."""
    (fold,) = [c for c in set2_curves.curves if c.type == "fold"]
    rows, cell = carried_rows
    for p, pts in rows.items():
        f0 = np.array([r["f0_hz"] for r in pts])
        jumps = np.flatnonzero(np.diff(f0) < -0.02 * f0[:-1])
        assert jumps.size, (p, f0)
        k = int(jumps[0])
        assert np.all(np.abs(np.diff(f0[: k + 1])) < 0.02 * f0[:k])  # one smooth locked run
        boundary = 0.5 * (pts[k]["x"] + pts[k + 1]["x"])
        assert abs(_curve_length(fold, p) - boundary) <= cell, (p, f0, boundary)


def test_cli_curves_in_the_json_and_over_the_plot(monkeypatch, tmp_path, capsys):
    """The command's wiring with the map and the curves stood in for (their physics is in the
    slow tests below): the contract's ``curves`` in the JSON, drawn over --plot, exit 3 and a
    line on stderr when a curve stops inside the map."""
    import json

    from casvoice.continuation.bifurcation_curves import Curve
    from casvoice.experiments import map_curves
    from casvoice.sweeps import PointResult, SweepResult

    x, y = rm.Axis("p_sub", 1700.0, 1900.0, 2), rm.Axis("length", 0.188, 0.176, 2)
    point = {"regime": "periodic", "regime_k": 1, "f0_hz": 470.0, "closes": True,
             "lyapunov": -100.0, "lyapunov_spread": 1.0, "open_quotient": 0.6}
    sweep = SweepResult([PointResult({"x": vx, "y": vy}, "ok", {"x": vx, "y": vy, **point})
                         for vy in y.values() for vx in x.values()])
    monkeypatch.setattr(rm, "regime_map", lambda model, x, y, *a, **k: rm.RegimeMap(
        x, y, model, "independent", sweep))
    calls = []

    def fake_curves(model, x, y, *, along, at, dt, stop_after, types, marks, earlier,
                    returns, start):
        assert (returns, start) == (1, None)  # the defaults: period-1, from the axis' START
        calls.append((along, at, stop_after, types, marks, len(earlier)))
        c = Curve("fold", ("p_sub", "length"), [(1700.0, 0.1837), (1900.0, 0.1756)],
                  start=(1800.0, 0.1796), stops=[
                      {"direction": -1, "stopped": "range", "message": "", "points": 1},
                      {"direction": 1, "stopped": stop, "message": "why", "points": 1}])
        return map_curves.MapCurves("length", at, [c], "range", "", [], [])

    monkeypatch.setattr(map_curves, "bounding_curves", fake_curves)
    args = ["map", "--case", "set2", "--x", "p_sub=1700:1900:2", "--y",
            "length=0.188:0.176:2", "--curves", "--json"]
    for stop, status in (("range", 0), ("ds_min", 3)):
        plot = tmp_path / f"{stop}.png"
        assert main([*args, "--plot", str(plot)]) == status
        captured = capsys.readouterr()
        out = json.loads(captured.out)
        (c,) = out["curves"]
        assert c["type"] == "fold" and c["points"] == [[1700.0, 0.1837], [1900.0, 0.1756]]
        (line,) = out["curves_from"]
        assert line["along"] == "length" and line["at"] == 1800.0
        assert plot.read_bytes()[:4] == b"\x89PNG"
        assert ("stopped inside the map (ds_min): why" in captured.err) == (status == 3)
    # the branch along y, at the middle of x, every curve type
    assert calls == [("y", 1800.0, None, CURVE_TYPES, [], 0)] * 2
    # two --curves-at values: a branch at each, each curve located on the other's line, the
    # second told of the first's curves (so that it does not continue them again)
    calls.clear()
    stop = "range"  # noqa: F841 (read by fake_curves)
    assert main([*args, "--curves-at", "1750,1850"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [line["at"] for line in out["curves_from"]] == [1750.0, 1850.0]
    assert len(out["curves"]) == 2
    assert calls == [("y", 1750.0, None, CURVE_TYPES, [("p_sub", 1850.0)], 0),
                     ("y", 1850.0, None, CURVE_TYPES, [("p_sub", 1750.0)], 1)]


def test_the_grazing_minimum_is_continuous_and_fourth_order():
    """The grazing function's refined minimum (the cubic through the two samples that bracket
    dΔW1/dt = 0, ΔW1 and its derivative at both) on analytic ΔW1(t):

    * m + A (1 − cos ω(t − t0)), whose minimum is m: the error falls as Δt⁴;
    * the same plus B (t − t0)³ (a lopsided minimum): as t0 moves across the samples the
      refined minimum drifts smoothly, with no step where the lowest sample or the bracket
      changes. A parabola through the three lowest samples steps there by over ten times its
      drift (checked here too): those steps were the kinks that stopped the grazing curve."""
    from casvoice.continuation.bifurcation_curves import _bracketing_cubic

    m, A, w = 1e-4, 2e-4, 2 * np.pi * 200.0

    def samples(t0, dt, B=0.0):
        t = np.arange(-10, 11) * dt
        d = m + A * (1 - np.cos(w * (t - t0))) + B * (t - t0) ** 3
        return d, A * w * np.sin(w * (t - t0)) + 3 * B * (t - t0) ** 2

    def cubic(t0, dt, B=0.0):
        d, r = samples(t0, dt, B)
        j, h = _bracketing_cubic(d, r, dt, int(np.argmin(d)))
        return h[0] * d[j] + h[1] * dt * r[j] + h[2] * d[j + 1] + h[3] * dt * r[j + 1]

    def parabola(t0, dt, B=0.0):
        d, _ = samples(t0, dt, B)
        k = int(np.argmin(d))
        u, D = d[k + 1] - d[k - 1], d[k - 1] - 2 * d[k] + d[k + 1]
        return d[k] - u * u / (8 * D)

    errors = [max(abs(cubic(f * dt, dt) - m) for f in (0.13, 0.37, 0.5, 0.81))
              for dt in (1e-4, 5e-5, 2.5e-5)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7), (errors, orders)

    def roughness(refine):  # largest step over the median step, t0 swept over two samples
        v = np.array([refine(t0, 1e-4, 2e3) for t0 in 1e-4 * np.linspace(-0.5, 1.5, 81)])
        steps = np.abs(np.diff(v))
        return np.max(steps) / np.median(steps)

    assert roughness(cubic) < 3 < 10 < roughness(parabola)
