"""Continuation of the coupled model's orbits in the tube length (issue 9 §5): the locked
branch of set 2 through its grazing and fold, checked against simulations that carry the
state from length to length."""

import numpy as np
import pytest

from casvoice.engines import simulate
from casvoice.experiments.straight_tube import continue_tube_orbits, tube_model


@pytest.fixture(scope="module")
def branch():
    rows = []

    def on_point(pt, fam):
        m = fam.map(pt.x, pt.mu)
        rows.append({"L": pt.mu, "f0": 1 / m.period, "stable": pt.stable, "label": pt.label,
                     "s": pt.x, "section": fam.section(pt.mu)})
        return pt.label != "fold"  # stop at the fold

    br, _ = continue_tube_orbits("set2", 0.186, 0.17, on_point=on_point, max_steps=30)
    return br, rows


def test_the_locked_branch_grazes_then_folds(branch):
    """Towards shorter tubes the locked orbit first stops closing (the grazing, min ΔW1 = ε)
    and then turns back at a fold, where a real multiplier crosses +1 and the continued
    orbit becomes unstable."""
    br, rows = branch
    kinds = [e.kind for e in br.events]
    assert kinds == ["grazing", "fold"], kinds
    graze, fold = br.events
    assert fold.mu < graze.mu < 0.186
    lam = fold.point.multipliers
    assert np.min(np.abs(lam - 1)) < 1e-3  # the critical multiplier, located
    assert all(r["stable"] for r in rows[:-1])


def test_stable_points_agree_with_carried_simulations(branch):
    """Every stable branch point's F0 against a simulation at that length started from the
    previous length's end (a carried sweep: the only way to stay on this branch, which
    coexists with another oscillation near the fold), F0 from the signal within 0.5 %."""
    from casvoice.analysis.oscillation import analyse_oscillation

    _, rows = branch
    stable = [r for r in rows if r["stable"]]
    assert len(stable) >= 5
    state = None
    for r in stable:
        model = tube_model(r["L"], "set2")
        sim = simulate(model, duration=0.3, scheme="accurate", state=state)
        f0 = analyse_oscillation(sim, skip=0.15).f0_hz  # from the run's start
        assert f0 == pytest.approx(r["f0"], rel=5e-3), r["L"]
        state = sim.final_state


def test_past_the_fold_the_locked_oscillation_is_lost(branch):
    """The fold is where the locked orbit ends: a run started on the branch's last orbit
    keeps its F0 a little above the fold's length and leaves it a little below."""
    from casvoice.analysis.oscillation import analyse_oscillation
    from casvoice.engines.results import RunState

    br, rows = branch
    fold = br.events[-1]
    r = rows[-1]
    z = r["section"].carried(r["s"])
    start = RunState("accurate", z, 2e-5, r["section"].n, float(r["section"].params.rho))
    f0 = {}
    for L in (fold.mu + 5e-4, fold.mu - 2e-3):
        sim = simulate(tube_model(L, "set2"), duration=0.4, scheme="accurate", state=start)
        f0[L] = analyse_oscillation(sim, skip=0.3).f0_hz
    above, below = f0[fold.mu + 5e-4], f0[fold.mu - 2e-3]
    assert above == pytest.approx(r["f0"], rel=5e-3)
    assert abs(below - r["f0"]) > 0.02 * r["f0"], (above, below)


@pytest.fixture(scope="module")
def doubling():
    """Set 1 from 0.40 m: the locked branch's fold (0.3895 m), back along the unstable
    branch to its period doubling, and the switch onto the doubled orbits."""
    from casvoice.continuation.coupled_branch import continue_doubled_orbits

    def stop_at_doubling(pt, fam):
        return pt.label != "period-doubling"

    br, fam = continue_tube_orbits("set1", 0.40, 0.385, on_point=stop_at_doubling,
                                   max_steps=40)
    (pd,) = br.events_of("period-doubling")
    rows = []

    def on_point(pt, f):
        m1 = f.map(pt.x, pt.mu, False)
        m2 = f.map(m1.s1, pt.mu, False)
        rows.append({"L": pt.mu, "periods": (m1.period, m2.period), "stable": pt.stable})
        return pt.mu > 0.352  # on to where it is strongly stable (|λ| ≈ 0.64 for P∘P)

    doubled = continue_doubled_orbits(fam, pd, (0.34, 0.40), max_steps=20, on_point=on_point)
    return br, pd, doubled, rows


def test_the_unstable_branch_doubles_its_period(doubling):
    br, pd, _, _ = doubling
    kinds = [e.kind for e in br.events]
    assert kinds[0] == "fold" and "period-doubling" in kinds
    assert br.events[0].mu < pd.mu  # the doubling lies on the branch after the fold
    assert not pd.point.stable  # ... which is unstable (a multiplier above +1 as well)
    assert np.min(np.abs(pd.point.multipliers + 1)) < 1e-6


def test_the_doubled_orbit_is_the_simulated_period_two_oscillation(doubling):
    """The doubled branch is stable below the fold, where simulations alternate two periods
    (the sweeps' "period-k" regime at 0.32–0.38 m): an independent run at the branch's last
    length alternates two periods too, with the same double period within 0.05 %. (How a
    double period splits into two depends on where each cycle is cut: the section ΔW1 = L
    rising for the orbit, the analysis' own crossing for the run.)"""
    from casvoice.analysis.oscillation import analyse_oscillation

    _, pd, doubled, rows = doubling
    assert len(rows) >= 2 and rows[-1]["stable"]
    assert rows[-1]["L"] < pd.mu
    r = rows[-1]
    sim = simulate(tube_model(r["L"], "set1"), duration=0.6, scheme="accurate")
    osc = analyse_oscillation(sim, skip=0.3)
    assert osc.regime == "period-k" and osc.k == 2
    P = np.asarray(osc.periods)
    sim_pair = np.array([np.mean(P[0::2]), np.mean(P[1::2])])
    assert sim_pair.sum() == pytest.approx(sum(r["periods"]), rel=5e-4)
    for pair in (sim_pair, np.array(r["periods"])):
        assert abs(pair[0] - pair[1]) > 0.01 * pair.mean()


@pytest.mark.slow
def test_set2_goes_on_past_its_torus_to_the_second_harmonics_lock():
    """Set 2 from 0.195 m to 0.16 m (issue 19 item 4). The branch used to stop just past its
    torus, at 0.1827 m, ``ds_min``: the section's level had come to the orbit's largest
    ΔW1 (no switch on those orbits), its "second fold" there the orbit touching the
    section. It now moves its section before that, goes back up the unstable side to a
    fold, down again, and reaches the range's end on a stable closing orbit with 2F0 ≈ F1,
    the second harmonic on the resonance: a run started on that orbit keeps its F0
    (within 0.5 %), F1 (the tube's, from its FEM) is 2F0 within 5 %."""
    from casvoice.analysis.oscillation import analyse_oscillation
    from casvoice.engines.results import RunState
    from casvoice.tract.resonances import formants

    rows = []

    def on_point(pt, fam):
        rows.append({"L": pt.mu, "f0": 1 / fam.map(pt.x, pt.mu).period, "stable": pt.stable,
                     "s": pt.x, "section": fam.section(pt.mu)})

    br, _ = continue_tube_orbits("set2", 0.195, 0.16, on_point=on_point, max_steps=300)
    assert br.stopped == "range" and "re-levelled" in br.message, br.message
    kinds = [e.kind for e in br.events]
    assert "torus" in kinds and kinds.count("fold") >= 2, kinds
    r = rows[-1]
    assert 0.16 <= r["L"] < 0.1601 and r["stable"]  # the range's end, located to 0.05 mm
    z = r["section"].carried(r["s"])
    start = RunState("accurate", z, 2e-5, r["section"].n, float(r["section"].params.rho))
    model = tube_model(0.16, "set2")
    sim = simulate(model, duration=0.3, scheme="accurate", state=start)
    assert analyse_oscillation(sim, skip=0.1).f0_hz == pytest.approx(r["f0"], rel=5e-3)
    f1 = formants(model.geometry, model.n_elements, count=1, rho=model.glottis.rho,
                  c=model.glottis.c)[0]
    assert f1 / r["f0"] == pytest.approx(2.0, rel=0.05)
