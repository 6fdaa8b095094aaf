"""Pseudo-arclength continuation against problems with known answers: the fold of cycles of
the Bautin normal form (radial and Cartesian Poincaré maps), the period-doubling cascade of
the logistic map with branch switching, the Neimark–Sacker point of the delayed logistic map,
and the stops of a failing or interrupted continuation."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from casvoice.continuation.arclength import (
    Branch,
    ContinuationError,
    EventFunction,
    Problem,
    continue_branch,
    iterate_map,
    map_problem,
    switch_period_doubling,
)
from casvoice.errors import CasvoiceError

TWO_PI = 2.0 * math.pi
IVP = dict(method="DOP853", rtol=1e-12, atol=1e-13)

# ---------------------------------------------------------------------------------------------
# Bautin normal form r' = μ r + r³ − r⁵, θ' = 1: cycles on μ = r⁴ − r², fold at r² = 1/2,
# μ = −1/4, radial multiplier exp(2π f'(r)) with f'(r) = 2r²(1 − 2r²) on the branch.


def radial_map(x, mu):
    """r after one turn (T = 2π) with the variational equations for ∂r/∂r0 and ∂r/∂μ."""

    def rhs(t, y):
        r, a, b = y
        fr = mu + 3 * r**2 - 5 * r**4
        return [mu * r + r**3 - r**5, fr * a, fr * b + r]

    r, a, b = solve_ivp(rhs, (0.0, TWO_PI), [x[0], 1.0, 0.0], **IVP).y[:, -1]
    return np.array([r]), np.array([[a]]), np.array([b])


def cartesian_map(x, mu):
    """The Poincaré map of the section y = 0, x > 0 of the Cartesian form: the flow over
    exactly 2π (θ' = 1), with the 2 × 2 variational matrix and the μ-sensitivity."""

    def rhs(t, u):
        px, py = u[0], u[1]
        rho = px * px + py * py
        g, h = mu + rho - rho * rho, 2.0 * (1.0 - 2.0 * rho)
        f = [g * px - py, px + g * py]
        a = np.array([[g + h * px * px, -1.0 + h * px * py], [1.0 + h * px * py, g + h * py * py]])
        phi, s = u[2:6].reshape(2, 2), u[6:8]
        return np.concatenate([f, (a @ phi).ravel(), a @ s + [px, py]])

    u0 = np.array([x[0], 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    u = solve_ivp(rhs, (0.0, TWO_PI), u0, **IVP).y[:, -1]
    return u[:1], u[2:3].reshape(1, 1), u[6:7]


def outer_r(mu):
    return math.sqrt((1 + math.sqrt(1 + 4 * mu)) / 2)


@pytest.mark.parametrize("poincare", [radial_map, cartesian_map], ids=["radial", "cartesian"])
def test_fold_of_cycles_of_the_bautin_normal_form(poincare):
    seen = []
    # start off the stable outer cycle at μ = −0.05, continue towards decreasing μ
    branch = continue_branch(
        map_problem(poincare),
        [outer_r(-0.05) + 1e-3],
        -0.05,
        direction=-1,
        ds=0.05,
        ds_max=0.1,
        mu_range=(-0.3, -0.02),
        on_point=seen.append,
    )
    assert branch.stopped == "range", branch.message
    # the last point lies on the bound itself, not within the location's tolerance of it
    # (a resumed branch recognises its end by its value)
    assert branch.points[-1].mu == pytest.approx(-0.02, rel=1e-14, abs=0)  # after the fold
    assert seen == branch.points
    folds = branch.events_of("fold")
    assert [e.kind for e in branch.events] == ["fold"]
    fold = folds[0]
    print(
        f"\n{poincare.__name__}: fold at mu + 1/4 = {fold.mu + 0.25:.2e}, "
        f"r^2 - 1/2 = {fold.point.x[0] ** 2 - 0.5:.2e}, {len(branch)} points"
    )
    assert abs(fold.mu + 0.25) < 1e-6 and fold.converged
    assert abs(fold.point.x[0] ** 2 - 0.5) < 1e-5
    assert abs(fold.point.multipliers[0] - 1.0) < 1e-6
    assert fold.point in branch.points and fold.point.label == "fold"
    r = branch.x[:, 0]
    # through the fold: ends on the inner branch at the range end
    assert branch.mu[-1] == pytest.approx(-0.02, abs=1e-12)
    assert r[-1] ** 2 == pytest.approx((1 - math.sqrt(1 - 0.08)) / 2, abs=1e-8)
    assert np.max(np.abs(branch.mu - (r**4 - r**2))) < 1e-9
    lam = np.array([p.multipliers[0] for p in branch.points])
    assert np.max(np.abs(lam.imag)) == 0
    assert np.max(np.abs(lam.real - np.exp(TWO_PI * 2 * r**2 * (1 - 2 * r**2)))) < 1e-7
    off = np.abs(r**2 - 0.5) > 1e-3
    assert np.all(branch.stable[off] == (r[off] ** 2 > 0.5))
    assert np.sum(off & (r**2 > 0.5)) >= 3 and np.sum(off & (r**2 < 0.5)) >= 3


def test_folds_of_a_circle_with_both_predictors_and_scaling():
    """x² + (μ/10)² = 1 : folds at μ = ±10 where x = 0; the loop is followed around, and
    the continuation stops where it comes back to its start ("loop"), after one turn: an
    arclength of 2π in the scaled variables (x, μ/10), to within a step."""

    def residual(x, mu):
        return (
            np.array([x[0] ** 2 + (mu / 10) ** 2 - 1]),
            np.array([[2 * x[0]]]),
            np.array([mu / 50]),
        )

    for predictor in ("tangent", "secant"):
        branch = continue_branch(
            residual,
            [1.0],
            0.0,
            ds=0.05,
            ds_max=0.2,
            max_steps=60,
            scale=[1.0, 10.0],
            predictor=predictor,
        )
        assert branch.stopped == "loop" and "first point" in branch.message
        assert branch.end_mu == 0.0  # the first point's parameter, where it closes
        assert branch.points[-1].s == pytest.approx(TWO_PI, abs=0.2)
        folds = [e.mu for e in branch.events_of("fold")]
        assert len(folds) == 2
        assert np.allclose(np.abs(folds), 10.0, rtol=0, atol=1e-9), folds
        assert np.all(np.abs(branch.x[:, 0] ** 2 + (branch.mu / 10) ** 2 - 1) < 1e-12)


def test_the_chord_test_follows_a_branch_whose_jacobian_is_tilted():
    """The unit circle x² + μ² = 1 with its Jacobian's gradient tilted by ±20° (alternating
    with the point, as finite-difference columns of an ill-conditioned defining system tilt
    the null vector): consecutive tangents then differ by up to 40°, beyond max_turn (30°),
    and the tangent test stops the branch (ds_min) though every point lies on the circle. The
    chord test with the secant predictor bounds what matters, the corrected point's
    departure from its predictor, and goes on to μ = 0.9 with every point on the circle."""
    tilt = math.radians(20.0)

    def residual(x, mu):
        gx, gm = 2 * x[0], 2 * mu
        c, s_ = math.cos(tilt), math.sin(tilt)
        sign = 1.0 if int(round(1e3 * math.atan2(mu, x[0]))) % 2 else -1.0
        rx, rm = c * gx - sign * s_ * gm, sign * s_ * gx + c * gm  # the gradient, rotated
        return np.array([x[0] ** 2 + mu**2 - 1]), np.array([[rx]]), np.array([rm])

    tangent = continue_branch(residual, [1.0], 0.0, ds=0.05, ds_max=0.05, max_steps=60,
                              mu_range=(-0.1, 0.9), detect=(), max_newton=40)
    assert tangent.stopped == "ds_min" and "tangent turned" in tangent.message
    chord = continue_branch(residual, [1.0], 0.0, ds=0.05, ds_max=0.05, max_steps=60,
                            mu_range=(-0.1, 0.9), detect=(), max_newton=40,
                            predictor="secant", turn_test="chord")
    assert chord.stopped == "range" and chord.mu[-1] == pytest.approx(0.9), chord.message
    assert np.all(np.abs(chord.x[:, 0] ** 2 + chord.mu**2 - 1) < 1e-9)
    with pytest.raises(ContinuationError, match="turn_test must be"):
        continue_branch(residual, [1.0], 0.0, turn_test="angle")


# ---------------------------------------------------------------------------------------------
# logistic map x → μ x (1 − x): fixed point 1 − 1/μ with multiplier 2 − μ, period doubling at
# μ = 3; 2-cycle (μ + 1 ± √((μ + 1)(μ − 3)))/(2μ) with multiplier −μ² + 2μ + 4, doubling at
# μ = 1 + √6; the 4-cycle doubles at μ = 3.5440903595519...


def logistic(x, mu):
    return mu * x * (1 - x), np.atleast_2d(mu * (1 - 2 * x)), x * (1 - x)


def logistic2(x, mu):
    """P∘P composed by hand (the caller-supplied doubled map)."""
    y = mu * x * (1 - x)
    return (
        mu * y * (1 - y),
        np.atleast_2d(mu**2 * (1 - 2 * y) * (1 - 2 * x)),
        (y * (1 - y) + mu * (1 - 2 * y) * x * (1 - x)),
    )


@pytest.fixture(scope="module")
def logistic_branch():
    return continue_branch(map_problem(logistic), [0.59], 2.5, ds=0.05, mu_range=(2.5, 3.3))


def test_period_doubling_of_the_logistic_map(logistic_branch):
    branch = logistic_branch
    assert branch.stopped == "range"
    assert [e.kind for e in branch.events] == ["period-doubling"]
    pd = branch.events[0]
    print(f"\nlogistic: period doubling at mu - 3 = {pd.mu - 3:.2e}")
    assert abs(pd.mu - 3) < 1e-6 and pd.converged
    assert np.allclose(branch.x[:, 0], 1 - 1 / branch.mu, rtol=0, atol=1e-12)
    lam = np.array([p.multipliers[0].real for p in branch.points])
    assert np.allclose(lam, 2 - branch.mu, rtol=0, atol=1e-12)
    assert all(p.stable for p in branch.points if p.mu < 3 - 1e-9)
    assert not any(p.stable for p in branch.points if p.mu > 3 + 1e-9)


@pytest.mark.parametrize("doubled", [None, logistic2], ids=["iterated", "by-hand"])
def test_branch_switching_onto_the_two_cycle(logistic_branch, doubled):
    pd = logistic_branch.events_of("period-doubling")[0]
    two = switch_period_doubling(
        logistic, pd, 1e-3, doubled=doubled, ds=0.02, ds_max=0.05, mu_range=(2.99, 3.5)
    )
    assert two.stopped == "range", two.message
    mu, x = two.mu, two.x[:, 0]
    root = np.sqrt((mu + 1) * (mu - 3))
    closed = np.minimum(
        np.abs(x - (mu + 1 + root) / (2 * mu)), np.abs(x - (mu + 1 - root) / (2 * mu))
    )
    assert np.max(closed) < 1e-10
    assert np.all(np.abs(x - (1 - 1 / mu)) > 1e-4)  # a 2-cycle, not the fixed point
    lam = np.array([p.multipliers[0].real for p in two.points])
    assert np.allclose(lam, -(mu**2) + 2 * mu + 4, rtol=0, atol=1e-10)
    pd2 = two.events_of("period-doubling")
    assert len(pd2) == 1 and not two.events_of("fold")
    print(
        f"\n2-cycle: max closed-form error {np.max(closed):.1e}, "
        f"period doubling at mu - (1 + sqrt 6) = {pd2[0].mu - (1 + math.sqrt(6)):.2e}"
    )
    assert abs(pd2[0].mu - (1 + math.sqrt(6))) < 1e-6


def test_branch_switching_onto_the_four_cycle(logistic_branch):
    pd = logistic_branch.events_of("period-doubling")[0]
    two = switch_period_doubling(logistic, pd, ds=0.02, ds_max=0.05, mu_range=(2.99, 3.5))
    p2 = iterate_map(logistic, 2)
    four = switch_period_doubling(
        p2, two.events_of("period-doubling")[0], ds=0.01, ds_max=0.02, mu_range=(3.4, 3.56)
    )
    assert four.stopped == "range", four.message
    for p in four.points:
        assert abs(iterate_map(logistic, 4)(p.x, p.mu)[0][0] - p.x[0]) < 1e-12
        assert abs(p2(p.x, p.mu)[0][0] - p.x[0]) > 1e-4
    pd4 = four.events_of("period-doubling")
    print(f"\n4-cycle: period doubling at mu - 3.5440903595519 = {pd4[0].mu - 3.5440903595519:.2e}")
    assert len(pd4) == 1 and abs(pd4[0].mu - 3.5440903595519) < 1e-6


def test_iterate_map_jacobians_by_the_chain_rule():
    x, mu, h = np.array([0.3, 0.4]), 1.7, 1e-6
    p3 = iterate_map(delayed_logistic, 3)
    _, jx, jmu = p3(x, mu)
    fd = np.column_stack(
        [(p3(x + h * e, mu)[0] - p3(x - h * e, mu)[0]) / (2 * h) for e in np.eye(2)]
    )
    assert np.allclose(jx, fd, atol=1e-8)
    assert np.allclose(jmu, (p3(x, mu + h)[0] - p3(x, mu - h)[0]) / (2 * h), atol=1e-8)


# ---------------------------------------------------------------------------------------------
# delayed logistic map (x, y) → (μ x (1 − y), x): fixed point x = y = 1 − 1/μ, multipliers
# (1 ± i√(4μ − 5))/2 with |λ|² = μ − 1: a Neimark–Sacker (torus) bifurcation at μ = 2, where
# λ = exp(±iπ/3).


def delayed_logistic(x, mu):
    return (
        np.array([mu * x[0] * (1 - x[1]), x[0]]),
        np.array([[mu * (1 - x[1]), -mu * x[0]], [1.0, 0.0]]),
        np.array([x[0] * (1 - x[1]), 0.0]),
    )


def test_torus_bifurcation_of_the_delayed_logistic_map():
    branch = continue_branch(
        map_problem(delayed_logistic), [0.3, 0.35], 1.5, ds=0.05, mu_range=(1.5, 2.5)
    )
    assert branch.stopped == "range"
    assert [e.kind for e in branch.events] == ["torus"]
    ns = branch.events[0]
    lam = ns.point.multipliers
    print(f"\ndelayed logistic: torus at mu - 2 = {ns.mu - 2:.2e}")
    assert abs(ns.mu - 2) < 1e-6 and ns.converged
    assert np.allclose(np.abs(lam), 1, atol=1e-6)
    assert np.allclose(np.sort(np.angle(lam)), [-math.pi / 3, math.pi / 3], atol=1e-6)
    assert all(p.stable == (p.mu < 2) for p in branch.points if abs(p.mu - 2) > 1e-9)


# ---------------------------------------------------------------------------------------------
# stops


def parabola(limit=math.inf, fail=None, calls=None):
    """x = μ², with a residual that fails past μ = limit (raises or returns NaN)."""

    def residual(x, mu):
        if calls is not None:
            calls.append(mu)
            if len(calls) > 12:
                raise KeyboardInterrupt
        if mu > limit:
            if fail == "raise":
                raise ValueError("no orbit here")
            return np.array([np.nan]), np.array([[1.0]]), np.array([0.0])
        return np.array([x[0] - mu**2]), np.array([[1.0]]), np.array([-2 * mu])

    return residual


@pytest.mark.parametrize("fail", ["raise", "nan"])
def test_a_failing_corrector_stops_at_ds_min_keeping_the_points(fail):
    seen = []
    branch = continue_branch(
        parabola(1.7, fail), [1.0], 1.0, ds=0.1, ds_min=1e-4, ds_max=0.1, on_point=seen.append
    )
    assert isinstance(branch, Branch)
    assert branch.stopped == "ds_min"
    assert ("ValueError" if fail == "raise" else "not finite") in branch.message
    assert isinstance(branch.error, ContinuationError) and isinstance(branch.error, CasvoiceError)
    assert seen == branch.points and len(seen) >= 5
    assert np.all(branch.mu <= 1.7) and branch.mu[-1] > 1.7 - 1e-3
    assert np.allclose(branch.x[:, 0], branch.mu**2, atol=1e-12)


def test_interrupt_keeps_the_points():
    seen, calls = [], []
    branch = continue_branch(parabola(calls=calls), [1.0], 1.0, ds=0.1, on_point=seen.append)
    assert branch.stopped == "interrupted" and isinstance(branch.error, KeyboardInterrupt)
    assert seen == branch.points and len(seen) >= 3


def test_terminal_user_event_callback_and_max_steps():
    hit = EventFunction("x=2", lambda x, mu: x[0] - 2.0, terminal=True)
    problem = Problem(parabola(), events=[hit])
    branch = continue_branch(problem, [1.0], 1.0, ds=0.1)
    assert branch.stopped == "event" and branch.events[-1].kind == "x=2"
    assert abs(branch.points[-1].mu - math.sqrt(2)) < 1e-9
    assert branch.points[-1].label == "x=2" and branch.points[-1].tests["x=2"] == pytest.approx(0)

    count = []
    stop_at_4 = continue_branch(
        problem, [1.0], 1.0, on_point=lambda p: count.append(p) or len(count) < 4
    )
    assert stop_at_4.stopped == "callback" and len(stop_at_4) == 4
    assert continue_branch(problem, [1.0], 1.0, max_steps=5).stopped == "max_steps"

    with pytest.raises(ContinuationError, match="start does not converge"):
        continue_branch(parabola(0.5, "raise"), [1.0], 1.0)


def test_a_restart_goes_on_as_the_unbroken_continuation():
    """Stopped after k steps (a max_steps stop, as a kill would) and restarted from the last
    point a step ended on, through a JSON round trip of :class:`Restart`, the continuation
    gives the unbroken one's points, events and arclengths (the logistic map's period
    doubling at μ = 3 lies after the break; the circle's folds with a scale)."""
    import json

    from casvoice.continuation.arclength import Restart

    def circle(x, mu):
        return (np.array([x[0] ** 2 + (mu / 10) ** 2 - 1]), np.array([[2 * x[0]]]),
                np.array([mu / 50]))

    cases = [
        (map_problem(logistic), [0.59], 2.5, dict(ds=0.05, mu_range=(2.5, 3.3))),
        (Problem(circle), [1.0], 0.0, dict(ds=0.05, ds_max=0.2, scale=[1.0, 10.0])),
    ]
    for problem, x0, mu0, kw in cases:
        whole = continue_branch(problem, x0, mu0, max_steps=40, **kw)
        for k in (1, 4, 8):
            first = continue_branch(problem, x0, mu0, max_steps=k, **kw)
            assert first.stopped == "max_steps" and first.points[-1].ds_next is not None
            stored = json.loads(json.dumps(first.points[-1].restart.to_json()))
            rest = continue_branch(problem, [9.0], 0.0, max_steps=40,
                                   restart=Restart.from_json(stored), **kw)
            joined = first.points + rest.points
            assert len(joined) == len(whole.points) and rest.stopped == whole.stopped
            for a, b in zip(joined, whole.points):
                assert a.label == b.label and a.steps == b.steps
                assert abs(a.mu - b.mu) <= 1e-12 * (1 + abs(b.mu))
                assert np.allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
                assert abs(a.s - b.s) <= 1e-12 * (1 + b.s)
            kinds = [e.kind for e in first.events + rest.events]
            assert kinds == [e.kind for e in whole.events] and kinds
    with pytest.raises(ContinuationError, match="outside"):
        bad = Restart(np.array([0.6]), 2.6, np.array([0.0, 1.0]), ds=5.0)
        continue_branch(map_problem(logistic), [0.6], 2.6, ds=0.05, restart=bad)


def test_a_restart_on_the_doubled_branch_goes_on_as_the_unbroken_one(logistic_branch):
    """switch_period_doubling(restart=...) skips the switch and goes on along the 2-cycle
    exactly as the unbroken branch (its period doubling at 1 + √6 after the break)."""
    from casvoice.continuation.arclength import Restart

    pd = logistic_branch.events_of("period-doubling")[0]
    kw = dict(ds=0.02, ds_max=0.05, mu_range=(2.99, 3.5))
    whole = switch_period_doubling(logistic, pd, 1e-3, max_steps=40, **kw)
    first = switch_period_doubling(logistic, pd, 1e-3, max_steps=3, **kw)
    rest = switch_period_doubling(logistic, pd, 1e-3, max_steps=40,
                                  restart=Restart.from_json(first.points[-1].restart.to_json()),
                                  **kw)
    joined = first.points + rest.points
    assert len(joined) == len(whole.points) and rest.stopped == whole.stopped == "range"
    for a, b in zip(joined, whole.points):
        assert a.label == b.label and abs(a.mu - b.mu) <= 1e-12
        assert np.allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
    assert [e.kind for e in rest.events] == ["period-doubling"]


def test_a_resumed_closed_branch_still_closes():
    """The circle stopped after 10 steps and resumed from its last point (the restart carries
    the branch's first point, through JSON as a store keeps it): it closes at the same place
    as the unbroken run."""
    from casvoice.continuation.arclength import Restart

    def residual(x, mu):
        return (np.array([x[0] ** 2 + (mu / 10) ** 2 - 1]), np.array([[2 * x[0]]]),
                np.array([mu / 50]))

    settings = dict(ds=0.05, ds_max=0.2, scale=[1.0, 10.0])
    whole = continue_branch(residual, [1.0], 0.0, max_steps=60, **settings)
    first = continue_branch(residual, [1.0], 0.0, max_steps=10, **settings)
    assert first.stopped == "max_steps"
    restart = Restart.from_json(first.points[-1].restart.to_json())
    rest = continue_branch(residual, restart.x, restart.mu, max_steps=60, restart=restart,
                           **settings)
    assert whole.stopped == rest.stopped == "loop"
    assert rest.points[-1].mu == pytest.approx(whole.points[-1].mu, abs=1e-12)
    assert len(first.points) + len(rest.points) == len(whole.points)


def test_a_range_end_lies_on_its_bound_whatever_the_location_tolerance():
    """The range end is located on the step by Illinois iterations to ``locate_tol``, then
    put on the bound itself: with a coarse tolerance the located point alone misses it (the
    branch r² = μ of the radial map's outer cycles bends, so the secant overshoots)."""
    branch = continue_branch(map_problem(radial_map), [outer_r(0.5)], 0.5, ds=0.3, ds_max=0.3,
                             mu_range=(0.3, 2.0), locate_tol=1e-3)
    assert branch.stopped == "range", branch.message
    assert branch.points[-1].mu == pytest.approx(2.0, rel=1e-13, abs=0)
    assert branch.points[-1].x[0] == pytest.approx(outer_r(2.0), rel=1e-8)
