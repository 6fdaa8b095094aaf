"""pulse_metrics (vectorised, linear in the run length) against the period-by-period loop it
replaced, kept here as the reference: real runs and synthetic edge cases, to 1e-12."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

import casvoice
from casvoice.analysis.metrics import PulseMetrics, positive_time, pulse_metrics
from casvoice.errors import ParameterError


def reference_pulse_metrics(sim, skip=None) -> PulseMetrics:
    """The original implementation: boolean masks over the whole run for every period."""
    t = sim.t
    start = t[0] + (0.5 * (t[-1] - t[0]) if skip is None else skip)
    opens = sim.switch_times[sim.switch_to_open & (sim.switch_times >= start)]
    closes = sim.switch_times[~sim.switch_to_open & (sim.switch_times >= start)]
    win = t >= start
    max_area = float(np.max(sim.glottal_area[win]) * 1e6) if win.any() else math.nan
    nan = math.nan
    if len(opens) < 2:
        return PulseMetrics(nan, nan, nan, nan, nan, max_area, 0, (float(start), float(t[-1])))
    T0, T1 = opens[0], opens[-1]
    periods = np.diff(opens)
    sel = (t >= T0) & (t <= T1)
    ts, dW1, flow = t[sel], sim.dW1[sel], sim.flow[sel]
    open_q = positive_time(ts, dW1) / (T1 - T0)
    mean_flow = np.trapezoid(flow, ts) / (T1 - T0)
    skews, peaks = [], []
    for a, b in zip(opens[:-1], opens[1:]):
        c = closes[(closes > a) & (closes < b)]
        if len(c) == 0:
            continue
        seg = (t >= a) & (t <= c[0])
        if seg.sum() < 2:
            continue
        k = int(np.argmax(sim.flow[seg]))
        tmax = t[seg][k]
        skews.append((tmax - a) / (c[0] - a))
        peaks.append(sim.flow[seg][k])
    return PulseMetrics(
        f0_hz=float(1.0 / np.mean(periods)),
        open_quotient=float(open_q),
        mean_flow_lps=float(mean_flow * 1e3),
        peak_flow_lps=float(np.mean(peaks) * 1e3) if peaks else nan,
        pulse_skew=float(np.mean(skews)) if skews else nan,
        max_area_mm2=max_area,
        periods=int(len(periods)),
        window_s=(float(T0), float(T1)),
    )


def assert_same(got: PulseMetrics, want: PulseMetrics):
    assert got.periods == want.periods
    for name in (
        "f0_hz",
        "open_quotient",
        "mean_flow_lps",
        "peak_flow_lps",
        "pulse_skew",
        "max_area_mm2",
    ):
        g, w = getattr(got, name), getattr(want, name)
        if math.isnan(w):
            assert math.isnan(g), name
        else:
            assert g == pytest.approx(w, rel=1e-12, abs=1e-12), name
    assert got.window_s == pytest.approx(want.window_s, rel=1e-12, abs=1e-12)


@pytest.fixture(scope="module")
def runs():
    out = {
        "glottis": casvoice.simulate("glottis", duration=0.5),
        "glottis-asym": casvoice.simulate("glottis-asym", duration=0.5),
    }
    from casvoice.presets import get_preset

    out["feedback"] = casvoice.simulate(get_preset("feedback"), duration=0.2)
    return out


@pytest.mark.parametrize("name", ["glottis", "glottis-asym", "feedback"])
@pytest.mark.parametrize("skip", [None, 0.0, 0.05, 0.13])
def test_matches_the_loop_on_real_runs(runs, name, skip):
    sim = runs[name]
    want = reference_pulse_metrics(sim, skip)
    assert want.periods >= 5 and not math.isnan(want.pulse_skew)
    assert_same(pulse_metrics(sim, skip), want)


def test_no_oscillation_after_the_end(runs):
    sim = runs["glottis"]
    got = pulse_metrics(sim, skip=sim.duration + 1.0)
    assert_same(got, reference_pulse_metrics(sim, skip=sim.duration + 1.0))
    assert got.periods == 0 and math.isnan(got.max_area_mm2)


def _synthetic(t, flow, switches, to_open, dW1=None):
    t = np.asarray(t, dtype=float)
    flow = np.asarray(flow, dtype=float)
    dW1 = flow - 0.1 if dW1 is None else np.asarray(dW1, dtype=float)
    return SimpleNamespace(
        t=t,
        flow=flow,
        dW1=dW1,
        glottal_area=np.maximum(dW1, 0.0),
        switch_times=np.asarray(switches, dtype=float),
        switch_to_open=np.asarray(to_open, dtype=bool),
    )


@pytest.mark.parametrize(
    "switches,to_open",
    [
        # a period without a closing, one whose opening phase has a single sample, ties
        ([0.1, 0.3, 1.0, 1.05, 1.2, 2.0, 2.5, 3.0, 3.4, 3.9], [1, 0, 1, 0, 1, 1, 0, 1, 0, 1]),
        # the last closing at the very last sample (an end index equal to the length)
        ([0.0, 1.0, 2.0, 4.9, 5.0], [1, 0, 1, 1, 0]),
        # switches exactly on samples, two closings in one period
        ([0.5, 0.7, 0.9, 1.5, 2.5, 2.6], [1, 0, 0, 1, 1, 0]),
        # closings only
        ([0.5, 1.5], [0, 0]),
        # no switch at all
        ([], []),
    ],
)
def test_matches_the_loop_on_edge_cases(switches, to_open):
    t = np.round(np.arange(0, 5.0 + 1e-9, 0.1), 12)
    flow = np.round(np.abs(np.sin(3 * t)), 1)  # rounded: plateaus, so the first maximum counts
    sim = _synthetic(t, flow, switches, to_open)
    for skip in (0.0, 0.4, 2.0):
        assert_same(pulse_metrics(sim, skip), reference_pulse_metrics(sim, skip))


def test_nan_flow_is_reported_as_the_loop_does():
    t = np.arange(0, 3.0 + 1e-9, 0.1)
    flow = np.sin(t) ** 2
    flow[[5, 7]] = np.nan
    sim = _synthetic(t, flow, [0.2, 1.0, 1.5, 2.2, 2.8], [1, 0, 1, 0, 1])
    assert_same(pulse_metrics(sim, 0.0), reference_pulse_metrics(sim, 0.0))


def test_a_long_run():
    """10^6 samples, 10^4 periods (the loop took minutes at this size; now linear)."""
    n_per, per = 10_000, 100
    t = np.arange(n_per * per + 1) * 1e-4
    phase = np.arange(len(t)) % per
    flow = np.where(phase < 60, np.sin(np.pi * phase / 60), 0.0)
    opens = t[::per][:-1]
    closes = opens + 60e-4 - 1e-6
    sw = np.column_stack([opens, closes]).ravel()
    sim = _synthetic(t, flow, sw, np.tile([True, False], n_per), dW1=flow - 0.01)
    m = pulse_metrics(sim, skip=0.0)
    assert m.periods == n_per - 1 and m.f0_hz == pytest.approx(100.0)
    assert m.peak_flow_lps == pytest.approx(1e3)
    assert m.pulse_skew == pytest.approx(30e-4 / (60e-4 - 1e-6))


# ---- decimated runs: the metrics come from every step all the same (issue 8 §5.6) ----------
@pytest.mark.parametrize("model,scheme,skip", [("glottis", "thesis", None),
                                               ("glottis-asym", "accurate", 0.13),
                                               ("feedback", "thesis", None),
                                               ("feedback", "accurate", 0.21)])
def test_observed_metrics_equal_the_full_rate_ones(model, scheme, skip):
    """PulseMetricsObserver, fed chunk by chunk, gives pulse_metrics of the same run kept in
    full (rounding of running sums aside), and a decimated run (every = 7) gives the same."""
    from casvoice.analysis.metrics import PulseMetricsObserver
    from casvoice.engines import simulate
    from casvoice.presets import get_preset

    params = get_preset(model).parameters
    full_obs = PulseMetricsObserver(params, 0.5, skip)
    full = simulate(model, duration=0.5, scheme=scheme, observe=full_obs)
    ref = pulse_metrics(full, skip=skip).to_dict()
    dec_obs = PulseMetricsObserver(params, 0.5, skip)
    dec = simulate(model, duration=0.5, scheme=scheme, every=7, observe=dec_obs)
    for got in (full_obs.result().to_dict(), dec_obs.result().to_dict()):
        assert got["periods"] == ref["periods"] > 10 and got["window_s"] == ref["window_s"]
        for k, v in ref.items():
            if isinstance(v, float):
                assert got[k] == pytest.approx(v, rel=1e-12), k
    # the decimated results are the full ones' every 7th sample; the switches are all there
    np.testing.assert_array_equal(dec.t, full.t[::7])
    np.testing.assert_array_equal(dec.x, full.x[::7])
    np.testing.assert_array_equal(dec.switch_times, full.switch_times)
    assert dec.steps == full.steps and dec.every == 7
    if model == "feedback":
        np.testing.assert_array_equal(dec.p_mouth, full.p_mouth[::7])
        assert dec.end["work_supplied"] == pytest.approx(full.end["work_supplied"], rel=1e-12)
    with pytest.raises(ParameterError, match="every 7th step"):
        pulse_metrics(dec)


def test_every_on_the_command_line(tmp_path, capsys):
    import json

    from casvoice.cli import main
    from casvoice.results_io import load_npz

    assert main(["simulate", "--duration", "0.3", "--json"]) == 0
    full = json.loads(capsys.readouterr().out)
    npz = tmp_path / "d.npz"
    assert main(["simulate", "--duration", "0.3", "--every", "10", "--out", str(npz),
                 "--json"]) == 0
    dec = json.loads(capsys.readouterr().out)
    for k in ("f0_hz", "open_quotient", "mean_flow_lps", "peak_flow_lps", "pulse_skew"):
        assert dec[k] == pytest.approx(full[k], rel=1e-12)
    assert dec["every"] == 10 and dec["steps"] == full["steps"]
    d = load_npz(npz)
    assert d["every"] == 10 and len(d["t"]) == full["steps"] // 10 + 1
    assert main(["simulate", "--preset", "feedback", "--every", "5", "--wav",
                 str(tmp_path / "v.wav")]) == 2
    assert "anti-alias" in capsys.readouterr().err and not (tmp_path / "v.wav").exists()
