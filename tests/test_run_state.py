"""A run's whole carried state, returned at its end and accepted at a start (issue 9 §3):
a run split in two equals the unbroken run to rounding; the tract state maps between tubes
through the normalised arc length."""

import json

import numpy as np
import pytest

from casvoice.coupled_model import CoupledModel
from casvoice.engines import simulate
from casvoice.engines.accurate import Z
from casvoice.engines.run import RunState
from casvoice.errors import ParameterError
from casvoice.experiments.straight_tube import TUBE_SETS
from casvoice.tract import expansion


@pytest.mark.parametrize("model", ["glottis", "feedback"])
@pytest.mark.parametrize("scheme", ["thesis", "accurate"])
def test_a_split_run_equals_the_unbroken_run(model, scheme):
    """Split at an arbitrary time (not a chunk boundary, not a multiple of the snapshot
    interval): the continued run takes the same steps from the same carried state. The last
    steps of the first part are taken one by one by the interpreted step, the rest compiled,
    so the agreement is to rounding, not bitwise."""
    full = simulate(model, duration=0.3, scheme=scheme)
    first = simulate(model, duration=0.1234, scheme=scheme)
    st = first.final_state
    assert st.t == pytest.approx(first.t[-1], abs=1e-15) and st.scheme == scheme
    np.testing.assert_allclose(st.x, first.x[-1], rtol=0, atol=1e-12 * np.max(np.abs(first.x)))
    second = simulate(model, duration=0.3 - st.t, scheme=scheme, state=st)
    i = int(np.searchsorted(full.t, second.t[0] - 1e-12))
    n = len(second.t)
    assert n == len(full.t) - i and first.steps + second.steps == full.steps
    np.testing.assert_allclose(second.t, full.t[i:], rtol=0, atol=1e-13)
    np.testing.assert_allclose(second.x, full.x[i:], rtol=0, atol=1e-10 * np.max(np.abs(full.x)))
    np.testing.assert_array_equal(second.mode, full.mode[i:])
    z_scale = np.max(np.abs(full.final_state.z))
    np.testing.assert_allclose(second.final_state.z, full.final_state.z, rtol=0,
                               atol=1e-10 * z_scale)
    if model == "feedback":
        np.testing.assert_allclose(second.p_c, full.p_c[i:], rtol=0,
                                   atol=1e-8 * np.max(np.abs(full.p_c)))
        # the work adds up across the split
        w = first.end["work_supplied"] + second.end["work_supplied"]
        assert w == pytest.approx(full.end["work_supplied"], rel=1e-8)


@pytest.mark.parametrize("t_start", [2.2, 1000.0])
def test_a_run_started_late_keeps_its_last_step(t_start):
    """A run continued from a state at a late time takes duration/Δt steps and ends at its
    end: the step times are running sums whose rounding grows with t (at t = 2.2 s, 2e-12 s
    after 5000 steps), and a tolerance of 1e-12 of the duration dropped the last step there
    (a chained map then ended every point between two snapshots, replaying steps one by
    one). The glottis is autonomous, so the same run shifted in time is the reference."""
    dt, duration = 2e-5, 0.1
    ref = simulate("glottis", duration=0.05, scheme="accurate").final_state
    z = np.array(ref.z, float)
    assert z[Z["t"]] == pytest.approx(0.05)
    z[Z["t"]] = t_start
    late = RunState(ref.scheme, z, ref.dt, ref.n_nodes, ref.rho)
    a = simulate("glottis", duration=duration, dt=dt, scheme="accurate", state=ref)
    b = simulate("glottis", duration=duration, dt=dt, scheme="accurate", state=late)
    assert b.steps == a.steps == round(duration / dt)
    assert b.t[-1] == pytest.approx(t_start + duration, abs=1e-9)
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-9 * np.max(np.abs(a.x)))


def test_the_tract_state_maps_through_normalised_arc_length():
    """A run on one tube continues on another: with the same N node k goes to node k; with
    another N the nodal values are interpolated in s/L."""
    g = TUBE_SETS["set1"].glottis
    short = CoupledModel(glottis=g, geometry=expansion(0.3))
    a = simulate(short, duration=0.05, scheme="accurate")
    longer = short.with_(geometry=expansion(0.35))
    b = simulate(longer, duration=0.001, scheme="accurate", state=a.final_state)
    np.testing.assert_allclose(b.p_c[0], a.p_c[-1], rtol=1e-12)  # μ_1 carried over
    fine = short.with_(n_elements=150)
    c = simulate(fine, duration=0.001, scheme="accurate", state=a.final_state)
    assert c.p_c[0] == pytest.approx(a.p_c[-1], rel=1e-12)  # end nodes coincide
    assert c.p_mouth[0] == pytest.approx(a.p_mouth[-1], rel=1e-12)


def test_run_state_round_trips_through_json_and_refuses_mismatches():
    a = simulate("feedback", duration=0.02, scheme="accurate")
    st = RunState.from_json(json.loads(json.dumps(a.final_state.to_json())))
    np.testing.assert_array_equal(st.z, a.final_state.z)
    b = simulate("feedback", duration=0.01, scheme="accurate", state=st)
    assert b.t[0] == pytest.approx(a.t[-1])
    with pytest.raises(ParameterError, match="cannot start a run of the thesis scheme"):
        simulate("feedback", duration=0.01, scheme="thesis", state=st)
    with pytest.raises(ParameterError, match="either a state"):
        simulate("glottis", duration=0.01, x0=np.zeros(9), state=simulate("glottis").final_state)
    with pytest.raises(ParameterError, match="run state"):
        RunState.from_json({"z": [1.0]})
    # the glottis alone continues from a coupled state's glottis part, the tract at rest
    g = simulate("glottis", duration=0.01, scheme="accurate", state=st)
    np.testing.assert_allclose(g.x[0], st.x)
