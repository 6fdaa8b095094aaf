"""Engines against the NumPy oracle and against each other; compiled vs interpreted."""

import numpy as np
import pytest

from casvoice.analysis.metrics import pulse_metrics
from casvoice.engines import simulate
from casvoice.engines.reference import simulate_reference
from casvoice.glottis import N_STATE
from casvoice.presets import get_preset


@pytest.mark.parametrize("preset", ["glottis", "glottis-asym"])
def test_thesis_engine_matches_numpy_oracle(preset):
    """Same algorithm, independent implementations: agreement to rounding over 0.5 s."""
    pr = get_preset(preset)
    sim = simulate(pr, duration=0.5, scheme="thesis")
    ref = simulate_reference(pr.parameters, 0.5, 2e-5, pr.initial_state)
    t, x, mode = ref.t, ref.x, ref.mode
    assert sim.t.shape == t.shape
    np.testing.assert_array_equal(sim.mode, mode)
    np.testing.assert_allclose(sim.t, t, rtol=0, atol=1e-15)
    scale = np.max(np.abs(x), axis=0)
    assert np.max(np.abs(sim.x - x) / scale) < 1e-11
    assert len(sim.switch_times) > 100  # the run really self-oscillates and switches


def test_reference_code_flow_cutoff_matches_oracle():
    pr = get_preset("glottis")
    sim = simulate(pr, duration=0.2, flow_cutoff="zero")
    x = simulate_reference(pr.parameters, 0.2, 2e-5, pr.initial_state, flow_cutoff="zero").x
    np.testing.assert_allclose(sim.x, x, rtol=0, atol=1e-11 * np.max(np.abs(x)))


@pytest.mark.parametrize("scheme", ["thesis", "accurate"])
def test_compiled_equals_interpreted(scheme):
    a = simulate("glottis", duration=0.05, scheme=scheme, compile=True)
    b = simulate("glottis", duration=0.05, scheme=scheme, compile=False)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12 * np.max(np.abs(b.x)))


def test_accurate_and_thesis_agree_on_the_oscillation():
    """Different schemes, same physics: F0 and open quotient within 1 %."""
    ma = pulse_metrics(simulate("glottis", duration=0.4, scheme="accurate"))
    mt = pulse_metrics(simulate("glottis", duration=0.4, scheme="thesis", dt=5e-6))
    assert ma.periods > 10
    assert abs(ma.f0_hz - mt.f0_hz) / ma.f0_hz < 0.01
    assert abs(ma.open_quotient - mt.open_quotient) < 0.01


def test_initial_mode_from_state_not_rest():
    """The spec's initial state is closed (ΔW1 < 0) although the rest position is open."""
    sim = simulate("glottis", duration=0.001)
    assert sim.mode[0] == 0.0 and sim.dW1[0] < 0


def test_flow_stops_when_closed_and_is_nonnegative():
    sim = simulate("glottis", duration=0.1, scheme="accurate")
    assert np.all(sim.x[sim.mode == 0, 8] == 0.0)
    assert np.all(sim.x[:, 8] >= 0)


def test_asymmetry_breaks_fold_mirror_symmetry():
    """Symmetric folds move as mirror images (w21 = −w11); m21 = 1.2 m11 breaks that."""
    s = simulate("glottis", duration=0.1)
    np.testing.assert_allclose(s.state("w21"), -s.state("w11"), atol=1e-15)
    a = simulate("glottis-asym", duration=0.1)
    assert np.max(np.abs(a.state("w21") + a.state("w11"))) > 1e-5


@pytest.mark.parametrize("scheme,flow_cutoff",
                         [("thesis", "eps"), ("thesis", "zero"), ("accurate", "eps")])
def test_branched_step_equals_one_piece_step(scheme, flow_cutoff):
    """The engine's branched step (only the taken force law and switch branch run) against
    the one-piece SX step that evaluates both, on every carried state of a run: open,
    closed and switching steps alike."""
    from casvoice.engines import accurate, thesis
    from casvoice.engines.run import branched_step_function, step_function

    pr = get_preset("glottis")
    sim = simulate(pr, duration=0.03, scheme=scheme, flow_cutoff=flow_cutoff)
    p = np.concatenate([pr.parameters.vector(), [2e-5]])
    one = step_function(scheme, flow_cutoff)
    branched = branched_step_function(scheme, flow_cutoff)
    eng = thesis if scheme == "thesis" else accurate
    z = eng.initial_z(sim.x[0], 0.0, sim.mode[0])
    switches = 0
    for _ in range(sim.steps):
        z1, y1 = (np.array(a).ravel() for a in one(z, p))
        z2, y2 = (np.array(a).ravel() for a in branched(z, p))
        np.testing.assert_allclose(z2, z1, rtol=1e-14, atol=1e-18)
        np.testing.assert_allclose(y2, y1, rtol=1e-14, atol=1e-18)
        switches += y1[12] >= 0
        z = z1
    assert switches >= 6  # the comparison crossed both kinds of switch


@pytest.mark.parametrize("scheme", ["thesis", "accurate"])
def test_branched_step_keeps_the_derivatives(scheme):
    """CasADi differentiates through the conditionals: the Jacobians of the branched step
    (w.r.t. state and parameters) equal those of the one-piece step, on an open, a closed
    and a switching step. This is what continuation and Floquet analysis will build on."""
    from casvoice.engines import accurate, thesis
    from casvoice.engines.run import branched_step_function, step_function

    pr = get_preset("glottis")
    sim = simulate(pr, duration=0.03, scheme=scheme)
    p = np.concatenate([pr.parameters.vector(), [2e-5]])
    one, branched = step_function(scheme), branched_step_function(scheme)
    J1, J2 = one.jacobian(), branched.jacobian()
    eng = thesis if scheme == "thesis" else accurate
    k_switch = int(np.searchsorted(sim.t, sim.switch_times[0])) - 1  # the step that switches
    k_open = int(np.flatnonzero(sim.mode > 0.5)[5])
    k_closed = int(np.flatnonzero(sim.mode < 0.5)[5])
    for k in (k_open, k_closed, k_switch):
        z = eng.initial_z(sim.x[k], sim.t[k], sim.mode[k])
        if scheme == "thesis":  # give the switch quadratic its previous point
            z[N_STATE : 2 * N_STATE], z[2 * N_STATE + 1], z[2 * N_STATE + 3] = sim.x[k - 1], sim.t[k - 1], 1
        assert (float(branched(z, p)[1][12]) >= 0) == (k == k_switch)
        # Blocks d(z_next, y)/d(z, p). The mode (and thesis' have_prev flag) is discrete: its
        # derivative is meaningless and depends on how the branch is written, so it is left out.
        discrete = [eng.NZ - 1] if scheme == "accurate" else [eng.NZ - 2, eng.NZ - 1]
        rows = (discrete, [10])  # in z_next, in y
        blocks = zip(J1(z, p, *one(z, p)), J2(z, p, *branched(z, p)))
        for i, (a, b) in enumerate(blocks):
            a, b = np.array(a), np.array(b)
            for m in (a, b):
                m[rows[i // 2], :] = 0
                if i % 2 == 0:  # w.r.t. z
                    m[:, discrete] = 0
            assert np.all(np.isfinite(a))
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-13 * np.max(np.abs(a)))

