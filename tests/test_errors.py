"""Bad input raises a specific error that names the quantity and the fix."""

import math

import numpy as np
import pytest

from casvoice.analysis.metrics import pulse_metrics
from casvoice.engines import simulate
from casvoice.errors import DivergenceError, ParameterError, StepSizeError
from casvoice.parameters import GlottisParameters
from casvoice.presets import get_preset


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
    x0[4] = 1e300  # finite, but the first step overflows
    with pytest.raises(DivergenceError, match="diverged") as exc:
        simulate(pr, duration=0.01, x0=x0)
    assert exc.value.time is not None
    x0[4] = np.inf  # not a run's divergence: a bad initial state, named
    with pytest.raises(ParameterError, match="dw11"):
        simulate(pr, duration=0.01, x0=x0)


def test_runaway_folds_are_stopped():
    """Without contact stiffness and at 20 kPa the folds pass through each other: a physical-range error."""
    p = GlottisParameters().with_(k_H=0.0, p_sub=20000.0, physiological=False)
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


def _converged_f0(model):
    return pulse_metrics(simulate(model, duration=0.5, dt=2e-6, scheme="accurate")).f0_hz


@pytest.mark.parametrize("preset", ["glottis", "glottis-stiff", "feedback"])
def test_accurate_step_guard(preset):
    """The accurate scheme's guard (40 steps per period of the fastest linear oscillation:
    the folds' in-vacuo frequencies, the tract's F1) accepts only steps that keep F0 within
    1 % of the converged value (Δt = 2e-6 s), and refuses 1e-3 s with the step to use."""
    from casvoice.engines.accurate import max_step
    from casvoice.presets import get_preset

    model = get_preset(preset)
    f1 = None
    if preset == "feedback":
        from casvoice.tract.resonances import dirichlet

        f1 = dirichlet(model.system(), 1).frequencies_hz[0]
    limit = max_step(model.parameters, f1)
    assert 4e-5 < limit < 3e-4  # the bound is not vacuous: it admits the usual 2e-5 s and more
    ref = _converged_f0(model)
    for frac in (1.0, 0.7, 0.45, 0.2):
        dt = limit * frac
        f0 = pulse_metrics(simulate(model, duration=0.5, dt=dt, scheme="accurate")).f0_hz
        assert abs(f0 / ref - 1) < 0.01, (dt, f0, ref)
    with pytest.raises(StepSizeError, match="too long for the accurate scheme") as exc:
        simulate(model, duration=0.5, dt=1e-3, scheme="accurate")
    assert exc.value.suggested_dt == pytest.approx(limit)
    with pytest.raises(StepSizeError):
        simulate(model, duration=0.5, dt=limit * 1.01, scheme="accurate")


@pytest.mark.parametrize(
    "changes,word",
    [({"p_sub": True}, "p_sub"), ({"g": 11.2e-3}, "glottal gap g"), ({"k11": "100"}, "k11")],
)
def test_parameter_edges(changes, word):
    """A bool is not a pressure, a string not a stiffness, and the gap must stay below H0."""
    with pytest.raises(ParameterError, match=word):
        GlottisParameters().with_(**changes)


def test_run_shorter_than_a_step_is_refused():
    with pytest.raises(ParameterError, match="shorter than one step"):
        simulate("glottis", duration=1e-5, dt=2e-5)
    with pytest.raises(ParameterError, match="shorter than one step"):
        simulate("glottis", duration=0.2, dt=1.0)


def test_simulate_takes_a_coupled_preset_name_and_refuses_other_types():
    sim = simulate("feedback", duration=0.01)
    assert sim.p_mouth.shape == sim.t.shape and sim.model.name == "feedback"
    for bad in (None, 3.0):
        with pytest.raises(ParameterError, match="simulate takes.*CoupledModel"):
            simulate(bad, duration=0.01)
    with pytest.raises(ParameterError, match="unknown preset"):
        simulate("feedbak", duration=0.01)


def test_huge_runs_are_refused_up_front():
    with pytest.raises(ParameterError, match="GiB"):
        simulate("glottis", duration=1e9)
    with pytest.raises(ParameterError, match="GiB"):
        simulate("glottis", duration=1.0, dt=1e-12)


def test_initial_mode_is_explicit_or_from_the_state():
    sim = simulate("glottis", duration=0.001)
    assert sim.mode[0] == 0.0  # the spec's initial state is closed
    sim = simulate("glottis", duration=0.001, initial_mode="open")
    assert sim.mode[0] == 1.0
    with pytest.raises(ParameterError, match="initial_mode"):
        simulate("glottis", duration=0.001, initial_mode="ajar")


# ---- defect 13: the API refuses bad input by name --------------------------------------
@pytest.mark.parametrize("model", ["glottis", "feedback"])
@pytest.mark.parametrize(
    "state,word",
    [({}, "run state"), (np.zeros(8), "RunState"), ([0.0] * 12, "RunState"), ("end", "RunState")],
)
def test_a_state_that_is_not_a_run_state_is_named(model, state, word):
    with pytest.raises(ParameterError, match=word):
        simulate(model, duration=0.01, state=state)


def test_a_run_state_is_checked_against_the_run():
    """A glottis-alone state cannot continue a coupled run (it has no tract); a state whose
    vector has the wrong length or a NaN is refused naming the numbers it should hold; its
    JSON dict is as good as the state itself."""
    from casvoice.engines.run import RunState

    g = simulate("glottis", duration=0.01).final_state
    with pytest.raises(ParameterError, match=r"glottis alone .*no tract state .*initial_state"):
        simulate("feedback", duration=0.01, state=g)
    with pytest.raises(ParameterError, match="22 numbers"):
        simulate("glottis", duration=0.01, state=RunState(g.scheme, g.z[:-1], g.dt))
    z = g.z.copy()
    z[3] = np.nan
    with pytest.raises(ParameterError, match=r"not finite at entries \[3\]"):
        simulate("glottis", duration=0.01, state=RunState(g.scheme, z, g.dt))
    with pytest.raises(ParameterError, match="state.dt"):
        simulate("glottis", duration=0.01, state=RunState(g.scheme, g.z, -1.0))
    c = simulate("feedback", duration=0.01).final_state
    with pytest.raises(ParameterError, match=r"for the tract's ξ and σ at its 101 nodes"):
        simulate("feedback", duration=0.01, state=RunState(c.scheme, c.z[:-5], c.dt, 101, c.rho))
    again = simulate("glottis", duration=0.01, state=g.to_json())
    assert again.t[0] == pytest.approx(g.t)


def test_pulse_metrics_names_what_it_takes():
    for bad in (None, 3.0, np.zeros(5)):
        with pytest.raises(ParameterError, match="pulse_metrics takes a simulation"):
            pulse_metrics(bad)
    sim = simulate("glottis", duration=0.05)
    for skip in (math.nan, math.inf):
        with pytest.raises(ParameterError, match="skip"):
            pulse_metrics(sim, skip=skip)


@pytest.mark.parametrize(
    "x,word",
    [
        (np.full(4000, np.nan), "non-finite"),
        (np.r_[np.zeros(3999), np.inf], "non-finite"),
        (np.full(4000, 0.3), "constant"),
        (np.zeros(4000), "constant"),
        (np.ones(30), "longer signal"),
        (np.ones((2000, 2)), "one channel"),
    ],
)
def test_iaif_refuses_what_it_cannot_analyse(x, word):
    from casvoice.analysis.iaif import iaif

    with pytest.raises(ParameterError, match=word):
        iaif(x, 10000)


def test_iaif_refuses_a_bad_rate_or_order():
    from casvoice.analysis.iaif import iaif

    x = np.sin(2 * np.pi * 120 * np.arange(4000) / 1e4) + 0.01 * np.cos(np.arange(4000))
    for fs in (0.0, -1e4, math.nan, math.inf):
        with pytest.raises(ParameterError, match="sample rate"):
            iaif(x, fs)
    with pytest.raises(ParameterError, match="highpass_hz"):
        iaif(x, 1e4, highpass_hz=6000.0)  # above Nyquist
    with pytest.raises(ParameterError, match="vt_order"):
        iaif(x, 1e4, vt_order=2000)  # more coefficients than a quarter of the samples


def test_p_sub_has_a_physiological_bound_and_an_explicit_override():
    """1 MPa ran the accurate scheme to "F0 382 Hz" without a word: now a ParameterError
    naming the bound (Pa) and the way to lift it; lifted, the run goes and the parameters
    say so in their dict; 5000 Pa itself is allowed."""
    with pytest.raises(
        ParameterError,
        match=r"p_sub = 1e\+06 Pa is above its physiological "
        r"bound 5000 Pa.*physiological=False",
    ):
        simulate(GlottisParameters(p_sub=1e6), duration=0.01, scheme="accurate")
    with pytest.raises(ParameterError, match="physiological bound"):
        GlottisParameters().with_(p_sub=5001.0)
    assert GlottisParameters().with_(p_sub=5000.0).p_sub == 5000.0
    lifted = GlottisParameters(p_sub=1e6, physiological=False)
    sim = simulate(lifted, duration=0.01, scheme="accurate")
    assert sim.params.p_sub == 1e6 and sim.params.to_dict()["physiological"] is False
    assert GlottisParameters().with_(p_sub=6000.0, physiological=0).p_sub == 6000.0
    # the flag is not a model parameter: the compiled functions' vector is unchanged
    assert "physiological" not in GlottisParameters.names()
    assert len(lifted.vector()) == len(GlottisParameters.names())
    with pytest.raises(ParameterError, match="physiological"):
        GlottisParameters().with_(physiological=2)
    # the coupled model takes it through its glottis
    fb = get_preset("feedback")
    with pytest.raises(ParameterError, match="physiological bound"):
        _ = fb.with_(p_sub=9000.0).parameters
    assert fb.with_(p_sub=9000.0, physiological=False).parameters.p_sub == 9000.0


@pytest.mark.parametrize("name", GlottisParameters.names())
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_every_parameter_must_be_finite(name, value):
    with pytest.raises(ParameterError, match=f"parameter {name} = .* is not a finite number"):
        GlottisParameters().with_(**{name: value})
