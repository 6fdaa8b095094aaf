"""Bad input raises a specific error that names the quantity and the fix."""

import math

import numpy as np
import pytest

from casvoice.engines import simulate
from casvoice.errors import DivergenceError, ParameterError, StepSizeError
from casvoice.parameters import GlottisParameters, get_preset


@pytest.mark.parametrize(
    "change,word",
    [
        ({"m11": -1e-4}, "m11"),
        ({"eps": 0.0}, "eps"),
        ({"eps": -1e-5}, "eps"),
        ({"k12": 0.0}, "k12"),
        ({"rho": math.nan}, "rho"),
        ({"l": 4e-3}, "spring offset"),
        ({"b21": -0.1}, "b21"),
    ],
)
def test_non_physical_parameters(change, word):
    with pytest.raises(ParameterError, match=word):
        GlottisParameters().with_(**change)


def test_unknown_parameter_lists_the_known_ones():
    with pytest.raises(ParameterError, match="unknown parameter.*k13.*known: .*k11"):
        GlottisParameters().with_(k13=1.0)


def test_unknown_preset():
    with pytest.raises(ParameterError, match="available: glottis"):
        get_preset("nope")


def test_step_too_large_for_eps_names_the_step_to_use():
    with pytest.raises(StepSizeError, match="dt <=") as exc:
        simulate("glottis", duration=0.1, dt=8e-5)
    err = exc.value
    assert err.dt == 8e-5 and err.suggested_dt < 8e-5
    # the suggested step really satisfies the condition (the run then completes)
    sim = simulate("glottis", duration=0.1, dt=err.suggested_dt)
    assert 0.1 - err.suggested_dt < sim.t[-1] <= 0.1


def test_accurate_scheme_needs_no_step_condition():
    sim = simulate("glottis", duration=0.1, dt=8e-5, scheme="accurate")
    assert len(sim.switch_times) > 5


def test_nan_in_a_run_is_reported_with_its_time():
    pr = get_preset("glottis")
    x0 = pr.initial_state.copy()
    x0[4] = np.inf
    with pytest.raises(DivergenceError, match="diverged") as exc:
        simulate(pr, duration=0.01, x0=x0)
    assert exc.value.time is not None


def test_runaway_folds_are_stopped():
    """Without contact stiffness and at 20 kPa the folds pass through each other: a physical-range error."""
    p = GlottisParameters().with_(k_H=0.0, p_sub=20000.0)
    with pytest.raises(DivergenceError, match="physical range"):
        simulate(p, duration=0.3, dt=2e-6, scheme="accurate")


@pytest.mark.parametrize(
    "kw,word",
    [
        ({"dt": -1.0}, "dt"),
        ({"duration": 0.0}, "duration"),
        ({"scheme": "euler"}, "scheme"),
        ({"x0": np.zeros(3)}, "x0"),
    ],
)
def test_bad_run_arguments(kw, word):
    with pytest.raises(ParameterError, match=word):
        simulate("glottis", **kw)
