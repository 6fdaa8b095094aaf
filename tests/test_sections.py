"""The one Poincaré pass, the one Newton and the typed loss of a level section
(casvoice.continuation.sections), on problems whose answers are known in closed form: an
affine contraction (its fixed point and eigenvalues), a sampled cosine crossing a level (its
period), and a continuation whose map loses its section past a known parameter value."""

import math

import numpy as np
import pytest

from casvoice.continuation.arclength import continue_branch, map_problem
from casvoice.continuation.sections import (
    LevelSection,
    OpeningSection,
    Step,
    find_orbit,
    mid_level,
    run_pass,
    sorted_multipliers,
)
from casvoice.errors import CasvoiceError, LevelLostError, ParameterError
from casvoice.parameters import GlottisParameters


def test_newton_finds_the_fixed_point_of_an_affine_map_and_its_eigenvalues():
    """P(x) = A x + b: x* = (I − A)⁻¹ b; Newton is exact after one step, so the second map
    evaluation meets any tolerance; the multipliers are A's eigenvalues, largest first."""
    A = np.array([[0.5, 0.2, 0.0], [-0.1, 0.3, 0.0], [0.0, 0.0, -0.7]])
    b = np.array([1.0, -2.0, 0.5])
    fix = find_orbit(lambda x: (A @ x + b, A, "kept"), np.ones(3), tol=1e-14, max_iter=5)
    np.testing.assert_allclose(fix.x, np.linalg.solve(np.eye(3) - A, b), rtol=1e-14)
    assert fix.iterations == 2 and fix.value == "kept"
    expected = np.linalg.eigvals(A)
    assert np.allclose(sorted(np.abs(fix.multipliers), reverse=True),
                       sorted(np.abs(expected), reverse=True))
    assert abs(fix.multipliers[0]) == pytest.approx(0.7)  # the −0.7 leads, by modulus
    assert list(np.abs(sorted_multipliers(np.diag([0.1, -3.0, 2.0])))) == [3.0, 2.0, 0.1]


def test_newton_stops_with_a_named_error_on_nan_divergence_and_no_convergence():
    def nan_map(x):
        return np.full_like(x, np.nan), np.eye(x.size), None

    with pytest.raises(CasvoiceError, match="NaN"):
        find_orbit(nan_map, np.ones(2), tol=1e-12, max_iter=5)

    # x ↦ x + 1 + x³ has no fixed point near 1 whose Newton steps shrink: the residual grows
    def runaway(x):
        return x + 1 + x**3, np.diag(1 + 3 * x**2), None

    with pytest.raises(CasvoiceError, match="diverges|did not converge"):
        find_orbit(runaway, np.array([1.0]), tol=1e-12, max_iter=30)

    # a contraction too slow for the iteration budget: strict raises, lax returns the last point
    def slow(x):  # Newton on a map with a wrong Jacobian converges only linearly
        return 0.5 * x + 1.0, np.array([[0.3]]), None

    with pytest.raises(CasvoiceError, match="did not converge in 3"):
        find_orbit(slow, np.array([1.0]), tol=1e-15, max_iter=3)
    fix = find_orbit(slow, np.array([1.0]), tol=1e-15, max_iter=3, strict=False)
    # x ↦ x + (1 − x/2)/0.7 contracts towards 2 by 2/7 a step: two steps from 1
    assert fix.iterations == 3 and fix.x[0] == pytest.approx(2 - (2 / 7) ** 2, rel=1e-12)


class _Cosine:
    """A stepper whose opening is ΔW1(t) = c + a cos(ωt) (+ a ripple r cos(7ωt)), sampled at
    the step ends; its crossing of a level is located by the exact inverse of the cosine."""

    def __init__(self, c, a, omega, dt, ripple=0.0):
        self.c, self.a, self.w, self.dt, self.r = c, a, omega, dt, ripple

    def f(self, t):
        return self.c + self.a * math.cos(self.w * t) + self.r * math.cos(7 * self.w * t)

    def time(self, z):
        return z[0]

    def dW1(self, z):
        return self.f(z[0])

    def open_after(self, step):
        return True

    def step(self, z, jacobian):
        return Step(np.array([z[0] + self.dt]), False)

    def land(self, section, z):
        from scipy.optimize import brentq

        t = brentq(lambda t: self.f(t) - section.level, z[0], z[0] + self.dt, xtol=1e-15)
        return {"tau": np.array(t - z[0])}


def test_the_pass_returns_one_period_of_a_sampled_oscillation():
    """Started at the level on the way up, the pass ends at the next upward crossing: one
    period 2π/ω, to the root finder's accuracy; the sampled extremes are the cosine's."""
    omega, dt = 2 * math.pi * 123.0, 2e-5
    osc = _Cosine(1e-3, 5e-4, omega, dt)
    t0 = -math.pi / (2 * omega)  # c + a cos(ωt) rises through c here
    ps = run_pass(LevelSection(1e-3), osc, np.array([t0]))
    assert ps.period == pytest.approx(2 * math.pi / omega, rel=1e-10)
    assert ps.min_dW1 == pytest.approx(5e-4, rel=1e-4)  # refined between samples
    assert ps.max_dW1 == pytest.approx(1.5e-3, rel=1e-4)
    assert mid_level([ps.min_dW1, ps.max_dW1]) == pytest.approx(1e-3, rel=1e-4)


def test_a_ripple_below_the_level_does_not_end_the_period_when_re_armed_lower():
    """A ripple of 7ω makes ΔW1 cross the level upwards more than once a period: re-armed at
    the level, the pass ends at the ripple's next upward crossing (a fraction of the period);
    re-armed below the ripple's reach, it returns the whole period."""
    omega, dt = 2 * math.pi * 100.0, 1e-6
    T, level = 2 * math.pi / omega, 1e-3
    osc = _Cosine(level, 4e-4, omega, dt, ripple=1e-4)
    t = np.linspace(-T / 2, T / 2, 200_001)  # from the trough, one period
    f = np.array([osc.f(v) for v in t])
    k = np.flatnonzero((f[:-1] < level) & (f[1:] >= level))
    assert len(k) >= 2  # the premise: the ripple re-crosses the level
    from scipy.optimize import brentq

    ups = [brentq(lambda v: osc.f(v) - level, t[i], t[i + 1], xtol=1e-16) for i in k[:2]]
    start = np.array([ups[0]])
    short = run_pass(LevelSection(level), osc, start)
    whole = run_pass(LevelSection(level, rearm=0.65e-3), osc, start)
    assert short.period == pytest.approx(ups[1] - ups[0], rel=1e-6)
    assert short.period < 0.5 * T
    assert whole.period == pytest.approx(T, rel=1e-9)


def test_losing_the_level_is_a_typed_error():
    """An oscillation that no longer reaches down to the level: LevelLostError, a
    CasvoiceError, naming the level; the opening section says the glottis does not
    oscillate."""
    osc = _Cosine(1e-3, 1e-4, 2 * math.pi * 100.0, 2e-5)
    with pytest.raises(LevelLostError, match="no oscillation around that level") as err:
        run_pass(LevelSection(5e-4), osc, np.array([0.0]), max_period=0.05)
    assert isinstance(err.value, CasvoiceError) and "0.0005" in str(err.value)
    with pytest.raises(CasvoiceError, match="does not oscillate"):
        run_pass(OpeningSection(), osc, np.array([0.0]), max_period=0.02)


def test_a_level_section_is_checked():
    with pytest.raises(ParameterError, match="rearm"):
        LevelSection(1e-4, rearm=2e-4)
    with pytest.raises(ParameterError, match="finite"):
        LevelSection(float("nan"))
    p = GlottisParameters()
    with pytest.raises(ParameterError, match="above eps"):
        LevelSection(p.eps / 2).check(p)


def test_a_continuation_keeps_the_typed_cause_of_its_stop():
    """The fixed point x = μ/2 of P(x, μ) = (x + μ)/3 … followed in μ; past μ = 1 the map
    raises LevelLostError: the branch stops there (ds_min) and keeps that error as the cause
    of its stop, so a caller can tell a lost section from any other failure without reading
    the message (the coupled branch re-levels on it)."""

    def map_fn(x, mu):
        if mu > 1.0:
            raise LevelLostError("ΔW1 did not fall below and rise through the level: gone")
        return (x + mu) / 3, np.array([[1 / 3]]), np.array([1 / 3])

    branch = continue_branch(map_problem(map_fn), np.array([0.25]), 0.5, ds=0.1, ds_max=0.1,
                             ds_min=1e-4, mu_range=(0.0, 5.0), max_steps=100)
    assert branch.stopped == "ds_min"
    assert isinstance(branch.error.cause, LevelLostError)
    assert branch.mu.max() == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(branch.x[:, 0], branch.mu / 2, rtol=1e-9)
