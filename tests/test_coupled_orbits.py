"""Periodic orbits of the coupled glottis + tract model (issue 9 §4): Newton on the Poincaré
map of the whole state on the level section, the monodromy by AD with the tract's structure,
against the compiled engine, central differences and simulation."""

import numpy as np
import pytest

from casvoice.analysis.metrics import pulse_metrics
from casvoice.continuation.coupled_orbits import CoupledSection, coupled_orbit
from casvoice.continuation.sections import Step, run_pass
from casvoice.engines import simulate
from casvoice.errors import ParameterError
from casvoice.presets import get_preset


@pytest.fixture(scope="module")
def orbit():
    return coupled_orbit(get_preset("feedback"))


@pytest.fixture(scope="module")
def split_orbit():
    """The same orbit on the map whose switching steps split the tract (engines/switch_step):
    its monodromy carries dense steps between the convolution's runs."""
    return coupled_orbit(get_preset("feedback"), switching="split")


@pytest.fixture(params=["ramp", "split"])
def either_orbit(request, orbit, split_orbit):
    return orbit if request.param == "ramp" else split_orbit


def test_the_map_steps_as_the_compiled_engine():
    """The map's NumPy + SX stepping equals the engine's compiled chunks over 500 steps, with
    the engine's switching step (the map's default splits it: see
    tests/test_switch_step.py)."""
    m = get_preset("feedback")
    start = simulate(m, duration=0.05, scheme="accurate")
    ref = simulate(m, duration=0.01, scheme="accurate", state=start.final_state)
    sec = CoupledSection(m, 2e-4, switching="ramp")
    z = start.final_state.z.copy()
    for _ in range(ref.steps):
        z, _, _ = sec.reference_step(z)
    np.testing.assert_allclose(z, ref.final_state.z, rtol=0,
                               atol=1e-12 * np.max(np.abs(ref.final_state.z)))


def test_the_orbit_is_the_simulated_oscillation(orbit):
    assert orbit.residual < 1e-11 and orbit.iterations <= 8 and orbit.closes
    sim = simulate(get_preset("feedback"), duration=0.6, scheme="accurate")
    assert orbit.f0_hz == pytest.approx(pulse_metrics(sim).f0_hz, rel=5e-3)
    assert orbit.s0.size == 9 + 100 + 101  # x, ξ − ξ_0 at 100 nodes, μ at 101
    assert orbit.stable
    # the flow direction maps onto the section: a multiplier ≈ 0
    assert np.min(np.abs(orbit.multipliers)) < 1e-6


def test_the_monodromy_by_ad_equals_central_differences(either_orbit):
    orbit = either_orbit
    assert orbit.closes  # so that the split map has its switching steps
    sec, s = orbit.section, orbit.s0
    rng = np.random.default_rng(1)
    for _ in range(2):
        v = rng.standard_normal(s.size) * np.abs(s)
        h = 1e-6
        fd = (sec.map(s + h * v, jacobian=False).s1 - sec.map(s - h * v, jacobian=False).s1) / (2 * h)
        ad = orbit.monodromy @ v
        for block in ("x", "xi", "mu"):
            q = sec.SL[block]
            assert np.max(np.abs(fd[q] - ad[q])) < 1e-5 * np.max(np.abs(ad[q])), block


def test_the_uniform_shift_of_xi_is_a_symmetry():
    """Why the section measures ξ from ξ_0: shifting ξ everywhere leaves the step's μ and
    glottis unchanged (K annihilates constants), so it would be a multiplier 1 exactly."""
    m = get_preset("feedback")
    sec = CoupledSection(m, 2e-4)
    z = simulate(m, duration=0.05, scheme="accurate").final_state.z.copy()
    shifted = z.copy()
    shifted[sec.ZL["xi"]] += 0.37
    shifted[sec.ZL["sigma"]] += sec.tract.c * 0.37  # σ = μ + cξ with μ unchanged
    a, _, _ = sec.reference_step(z)
    b, _, _ = sec.reference_step(shifted)
    mu = lambda w: w[sec.ZL["sigma"]] - sec.tract.c * w[sec.ZL["xi"]]  # noqa: E731
    np.testing.assert_allclose(mu(b), mu(a), rtol=0, atol=1e-9 * np.max(np.abs(mu(a))))
    np.testing.assert_allclose(b[: sec.ZL["xi"].start], a[: sec.ZL["xi"].start], rtol=1e-12)


def test_section_errors():
    with pytest.raises(ParameterError, match="above eps"):
        CoupledSection(get_preset("feedback"), 1e-6)
    with pytest.raises(ParameterError, match="CoupledModel"):
        CoupledSection(get_preset("glottis"), 2e-4)


class _SteppedReference:
    """The reference pass of the section map: the values by the tract's formulas
    (:meth:`CoupledSection.reference_step`, not the constant matrix of the fast path), and the
    tangent's 210 columns stepped densely through them, never assembled from the structure."""

    def __init__(self, sec, V):
        self.sec, self.V, self.dt = sec, V, sec.dt
        self.time, self.dW1, self.open_after, self.land = (sec.time, sec.dW1, sec.open_after,
                                                           sec.land)

    def step(self, z, jacobian):
        z1, self._V_next, switched = self.sec.reference_step(z, self.V)
        return Step(z1, switched)

    def push(self, z, step):
        self.V = self._V_next


def test_the_structured_monodromy_equals_the_stepped_one(either_orbit):
    """The fast map (the tract as a constant linear map, its tangent rows by convolution,
    _LinearTract; a split switching step's dense Jacobian between the runs) against the
    reference that steps all 210 tangent columns through the tract's formulas: the same map
    and monodromy to rounding."""
    orbit = either_orbit
    sec, s = orbit.section, orbit.s0
    fast = sec.map(s)
    stepped = _SteppedReference(sec, sec.carried_jacobian())
    ps = run_pass(sec.section, stepped, sec.carried(s), tangent=stepped)
    ref = type(fast)(ps.landing["s"], ps.period, ps.landing["ds_dz"] @ stepped.V, ps.min_dW1,
                     ps.switches)
    assert fast.period == pytest.approx(ref.period, rel=1e-12)
    np.testing.assert_allclose(fast.s1, ref.s1, rtol=0, atol=1e-10 * np.abs(ref.s1).max())
    np.testing.assert_allclose(fast.jac, ref.jac, rtol=0, atol=1e-9 * np.abs(ref.jac).max())


def test_the_leading_multiplier_is_the_decay_rate_of_a_perturbation():
    """Independent of the monodromy: a perturbed orbit, iterated by the section map (the
    engine's stepping, see test_the_map_steps_as_the_compiled_engine) at the finer
    Δt = 1e-5 s, returns to the orbit at the rate |λ_1| per period (the slope of log|s_k − s*|
    over 25 periods; the leading multipliers are complex pairs of nearly equal modulus, so
    single ratios oscillate). |λ_1| itself depends on Δt (TR-BDF2 damps the tract modes it
    belongs to slightly too much at coarse steps): 0.677 at 2e-5 s, 0.731 at 1e-5 s, 0.739 at
    5e-6 s."""
    o = coupled_orbit(get_preset("feedback"), dt=1e-5)
    lam = abs(o.multipliers[0])
    assert 0.70 < lam < 0.76
    rng = np.random.default_rng(0)
    s = o.s0 * (1 + 1e-4 * rng.standard_normal(o.s0.size))
    dev = []
    for _ in range(30):
        s = o.section.map(s, jacobian=False).s1
        dev.append(np.linalg.norm(s - o.s0))
    k = np.arange(5, 30)
    rate = np.exp(np.polyfit(k, np.log(np.array(dev)[k]), 1)[0])
    assert rate == pytest.approx(lam, abs=0.03)
