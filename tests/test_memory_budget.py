"""A run's memory is estimated before it starts, against a stated budget (issue defects 6, 7):
the estimate bounds what the run and its pulse metrics really allocate, a run far over the
budget is refused at once with what it needs, what is allowed and the duration that fits,
and ``every`` longer than a chunk shrinks the results as it should.

The truth for "allocates" is tracemalloc's peak: NumPy registers every array buffer with it,
so it counts the results, snapshots and temporaries exactly, the same on every platform.
"""

import math
import re
import time
import tracemalloc

import numpy as np
import pytest

from casvoice.analysis.metrics import PulseMetricsObserver, pulse_metrics
from casvoice.cli import main
from casvoice.engines import driver, simulate
from casvoice.errors import ParameterError
from casvoice.presets import get_preset

BUDGET = driver.MEMORY_BUDGET_ENV


def _peak(work):
    """(result, peak bytes) of ``work()``, above what was allocated before it."""
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        out = work()
        return out, tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()


def _spy_estimates(monkeypatch):
    """The estimates the engines make, in order (driver.estimate_memory wrapped)."""
    seen = []
    real = driver.estimate_memory

    def spy(*args, **kwargs):
        est = real(*args, **kwargs)
        seen.append(est)
        return est

    monkeypatch.setattr(driver, "estimate_memory", spy)
    return seen


@pytest.mark.parametrize(
    "model,scheme,every",
    [
        ("glottis", "thesis", 1),
        ("glottis", "accurate", 7),
        ("feedback", "accurate", 1),
        ("feedback", "thesis", 7),
    ],
)
def test_what_a_run_and_its_metrics_allocate_stays_within_the_estimate(
    monkeypatch, model, scheme, every
):
    """2 s (10^5 steps): the peak of the run and of its pulse metrics (pulse_metrics of the
    full result, or the observer of a decimated run) is at most 1.2 times the estimate the
    engine made before it started, and at least half of it (the estimate is no blanket)."""
    simulate(model, duration=0.01, scheme=scheme, progress=False)  # compiled/loaded: not counted
    estimates = _spy_estimates(monkeypatch)
    duration = 2.0

    def work():
        obs = None if every == 1 else PulseMetricsObserver(get_preset(model).parameters, duration)
        sim = simulate(
            model, duration=duration, scheme=scheme, every=every, observe=obs, progress=False
        )
        return sim, (pulse_metrics(sim) if obs is None else obs.result())

    (sim, m), peak = _peak(work)
    assert m.periods > 100 and sim.steps >= duration / 2e-5  # a real, oscillating run
    est = estimates[0].total
    assert peak <= 1.2 * est, (peak, est)
    assert peak >= 0.5 * est, (peak, est)


@pytest.mark.parametrize("model", ["glottis", "feedback"])
def test_a_run_far_over_the_budget_is_refused_at_once_and_the_advice_fits(monkeypatch, model):
    """With a 40 MB budget a 1000 s run (hundreds of MB) is refused in well under a second,
    having allocated next to nothing; the message says what it needs and what is allowed,
    and the duration it names really runs within the budget."""
    simulate(model, duration=0.01, progress=False)  # compiled/loaded before the clock starts
    monkeypatch.setenv(BUDGET, "40e6")
    t0 = time.perf_counter()
    with pytest.raises(ParameterError) as exc:
        _, peak = _peak(lambda: simulate(model, duration=1000.0, progress=False))
    assert time.perf_counter() - t0 < 1.0
    msg = str(exc.value)
    assert "more than the 38.1 MiB allowed" in msg and f"the {BUDGET} budget" in msg
    need = float(re.search(r"need ([\d.e+]+) GiB", msg).group(1))
    assert need > 0.3  # 5e7 steps of 13 or more numbers: hundreds of MB at least
    fits = float(re.search(r"a duration of at most ([\d.e+-]+) s", msg).group(1))
    assert 1.0 < fits < 10.0
    _, peak = _peak(lambda: pulse_metrics(simulate(model, duration=fits, progress=False)))
    assert peak <= 40e6


def test_the_refusal_itself_allocates_nothing(monkeypatch):
    monkeypatch.setenv(BUDGET, "40e6")

    def refused():
        with pytest.raises(ParameterError, match="allowed"):
            simulate("feedback", duration=1e4, progress=False)

    _, peak = _peak(refused)
    assert peak < 5e6


def test_every_longer_than_a_chunk_shrinks_the_results():
    """Defect 6: the buffer of a decimated run held at least one column per chunk, so an
    ``every`` longer than a chunk (2000 steps) did not shrink it: 10^3 chunks kept ~26000
    numbers where the run keeps ceil(2e6 / 1e6) = 2 steps of 13. And the kept steps are the
    run's every-th, across chunk boundaries."""
    from casvoice.engines.driver import ChunkRunner, initial_outputs
    from casvoice.engines.run import chunk_function
    from casvoice.engines.scheme import STEP_INPUTS, get_scheme

    pr = get_preset("glottis")
    sch = get_scheme("thesis")
    F, _ = chunk_function(sch)
    y0 = initial_outputs(pr.initial_state, 0.0)
    p = STEP_INPUTS.pack(params=pr.parameters.vector(), dt=2e-5)
    runner = ChunkRunner(
        F, sch.initial_z(pr.initial_state, 0.0, 0.0), [p], 1000, head=y0, every=10**6
    )
    steps = 1000 * 2000
    assert runner.flat.size <= len(y0) * (math.ceil(steps / 10**6) + 2)
    full = simulate(pr, duration=0.3)
    dec = simulate(pr, duration=0.3, every=3000)  # 15000 steps: 7.5 chunks, 5 kept steps
    np.testing.assert_array_equal(dec.t, full.t[::3000])
    np.testing.assert_array_equal(dec.x, full.x[::3000])


def test_defect_6_runs_are_refused_by_name_not_by_numpy():
    """``every`` longer than a chunk and a run of 10^7 s: a ParameterError naming the
    duration that fits (the switches and snapshots of 5e11 steps), not numpy's
    _ArrayMemoryError; every = 0 is a ParameterError, not a ZeroDivisionError."""
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match=r"a duration of at most .* s \(--duration\)"):
        simulate("glottis", duration=1e7, every=10**8)
    assert time.perf_counter() - t0 < 1.0
    for bad in (0, -3, 1.5, True):
        with pytest.raises(ParameterError, match="every"):
            simulate("glottis", duration=0.01, every=bad)
        with pytest.raises(ParameterError, match="every"):
            simulate("feedback", duration=0.01, every=bad)


def test_the_command_line_refuses_before_any_work(monkeypatch, capsys, tmp_path):
    """Defect 7: ``simulate --duration 2000`` grew past 5 GB; now exit 2 at once, one line
    that names --duration and --every, and no file written."""
    monkeypatch.setenv(BUDGET, "1e9")
    out = tmp_path / "run.npz"
    t0 = time.perf_counter()
    code = main(["simulate", "--duration", "2000", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and time.perf_counter() - t0 < 2.0
    assert "need 15." in err and "allowed" in err and "(--duration)" in err
    assert "(--every" in err and not list(tmp_path.iterdir())
    code = main(["simulate", "--duration", "1e7", "--every", "100000000"])
    assert code == 2 and "(--duration)" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["abc", "-1", "0", "nan"])
def test_a_bad_budget_variable_is_named(monkeypatch, value):
    monkeypatch.setenv(BUDGET, value)
    with pytest.raises(ParameterError, match=BUDGET):
        simulate("glottis", duration=0.01)


def test_the_budget_is_half_of_memavailable_or_the_variable(monkeypatch):
    monkeypatch.setenv(BUDGET, "inf")
    assert driver.memory_budget()[0] == math.inf
    est = driver.check_memory(
        "x", 1e4, 2e-5, 1, 13, state_size=22, steps_inner=250, n_outer=8
    )  # 100 GB: passes with no limit, and runs nothing
    assert est.total > 5e10
    monkeypatch.setenv(BUDGET, "123456789")
    assert driver.memory_budget()[0] == 123456789.0
    monkeypatch.delenv(BUDGET)
    try:
        with open("/proc/meminfo") as f:
            avail = next(
                int(line.split()[1]) * 1024 for line in f if line.startswith("MemAvailable:")
            )
    except (OSError, StopIteration):
        pytest.skip("no MemAvailable on this system")
    budget, where = driver.memory_budget()
    room = driver._cgroup_room()
    want = 0.5 * (avail if room is None else min(avail, room))
    assert budget == pytest.approx(want, rel=0.1) and "50%" in where and BUDGET in where
