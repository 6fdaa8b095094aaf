"""Benchmarks: per-step cost and real-time factor of every engine, measured in one run.

``casvoice bench`` prints them; ``benchmarks/bench_glottis.py`` runs the same function.
Each figure is the best of ``repeats`` warm runs (compilation and caching excluded; the
one-off build time is reported separately). :func:`bench_shell` adds what a user at the
shell pays: whole ``casvoice`` commands in fresh processes (start-up, the engine's own
``wall_s``, analysis and output), beside the engine's figure.
"""

from __future__ import annotations

import math
import os
import platform
import time
import timeit
from pathlib import Path

import casadi as ca

from .engines import simulate
from .engines.coupled import MODAL_MIN_STEPS
from .engines.reference import simulate_reference
from .presets import get_preset
from .tract.modal import modal_basis


def machine() -> dict:
    """What the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": ca.__version__,
        "platform": platform.platform(),
    }


def _row(label, steps, wall, sim_time):
    return {
        "engine": label,
        "steps": int(steps),
        "wall_s": wall,
        "us_per_step": wall / steps * 1e6,
        "realtime_factor": sim_time / wall,
    }


def bench_glottis(quick: bool = False, repeats: int = 3, dt: float = 2e-5) -> dict:
    """Per-step cost of thesis/accurate, compiled and interpreted, and of the NumPy oracle."""
    preset = get_preset("glottis")
    rows = []
    builds = {}
    durations = {True: 0.2 if quick else 1.0, False: 0.02 if quick else 0.1}
    for scheme in ("thesis", "accurate"):
        for compiled in (True, False):
            d = durations[compiled]
            t0 = time.perf_counter()
            sim = simulate(preset, duration=d, dt=dt, scheme=scheme, compile=compiled)
            builds[f"{scheme}{'' if compiled else ' (interpreted)'}"] = time.perf_counter() - t0
            if compiled and not sim.compiled:
                label = f"{scheme}, compiled (no C compiler: interpreted)"
            else:
                label = f"{scheme}, {'compiled C' if compiled else 'interpreted CasADi'}"
            best = min(
                (
                    simulate(preset, duration=d, dt=dt, scheme=scheme, compile=compiled)
                    for _ in range(repeats)
                ),
                key=lambda s: s.wall_s,
            )
            rows.append(_row(label, best.steps, best.wall_s, best.duration))
    d = 0.01 if quick else 0.05
    walls = []
    for _ in range(1 if quick else 2):
        t0 = time.perf_counter()
        ref = simulate_reference(preset.parameters, d, dt)
        t = ref.t if hasattr(ref, "t") else ref[0]  # a Simulation, or (t, x, mode)
        walls.append(time.perf_counter() - t0)
    rows.append(_row("thesis, NumPy oracle", len(t) - 1, min(walls), t[-1]))
    oracle = rows[-1]["us_per_step"]
    for r in rows:
        r["speedup_vs_numpy"] = oracle / r["us_per_step"]
    return {"machine": machine(), "dt_s": dt, "glottis": rows, "first_run_s": builds}


_PEAK_SCRIPT = """
import resource, sys, time
from casvoice.presets import get_preset
from casvoice.engines import simulate
t = time.perf_counter()
sim = simulate(get_preset("feedback"), duration=float(sys.argv[1]))
print(time.perf_counter() - t, sim.steps, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def bench_coupled(quick: bool = False, repeats: int = 3, dt: float = 2e-5) -> dict:
    """Coupled model (oe tract, N = 100, feedback): µs/step and the peak memory of a long run.

    Each row has ``x_thesis``, its step's cost over the thesis scheme's coupled step measured
    in the same call (the accurate scheme's goal: ≤ 1); the schemes' runs alternate, so that
    a change in the machine's load falls on both. The peak resident memory is measured in a
    fresh process running the whole simulation (10 s, or 1 s with ``quick``), including
    Python, CasADi and the returned signals.
    """
    import subprocess
    import sys

    model = get_preset("feedback")
    rows = []
    d = 0.2 if quick else 1.0
    # (label, scheme, tract_basis): the accurate scheme's TR-BDF2 tract in both of its forms
    # (``casvoice.engines.coupled.use_modal``), each named, whatever the run length's default
    runs_of = (("thesis", "thesis", "nodal"),
               ("accurate, nodal tract", "accurate", "nodal"),
               ("accurate, modal tract", "accurate", "modal"))
    for _, scheme, basis in runs_of:  # build/compile or load
        simulate(model, duration=0.01, dt=dt, scheme=scheme, tract_basis=basis)
    runs = {label: [] for label, _, _ in runs_of}
    for _ in range(repeats):
        for label, scheme, basis in runs_of:
            runs[label].append(simulate(model, duration=d, dt=dt, scheme=scheme,
                                        tract_basis=basis))
    for label, _, _ in runs_of:
        best = min(runs[label], key=lambda s: s.wall_s)
        rows.append(
            _row(
                f"coupled {label}, compiled C, N = {model.n_elements}",
                best.steps,
                best.wall_s,
                best.duration,
            )
        )
    for r in rows:
        r["x_thesis"] = r["us_per_step"] / rows[0]["us_per_step"]
    basis_s = min(timeit.repeat(lambda: modal_basis(model.system().arrays), number=1, repeat=3))
    long = 1.0 if quick else 10.0
    out = subprocess.run(
        [sys.executable, "-c", _PEAK_SCRIPT, str(long)], capture_output=True, text=True, check=True
    ).stdout.split()
    wall, steps, rss_kb = float(out[0]), int(out[1]), int(out[2])
    return {
        "rows": rows,
        "modal_basis_ms": 1e3 * basis_s,
        "long_run": {
            "duration_s": long,
            "wall_s": wall,
            "steps": steps,
            "peak_rss_mb": rss_kb / 1024,
        },
    }


#: The floor of every command's start-up: the interpreter and the numerical libraries.
FLOOR_ARGV = ("-c", "import casadi, numpy, scipy.linalg")


def _time_process(argv, repeats: int, ok=(0,)) -> tuple[float, str]:
    """Best wall time (s) of ``python *argv`` in a fresh process, and its last stdout; an
    exit status outside ``ok`` raises."""
    import subprocess
    import sys

    best, out = math.inf, ""
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, *argv], capture_output=True, text=True)
        if proc.returncode not in ok:
            raise subprocess.CalledProcessError(proc.returncode, argv, proc.stdout, proc.stderr)
        best = min(best, time.perf_counter() - t0)
        out = proc.stdout
    return best, out


def bench_shell(quick: bool = False, repeats: int = 3) -> dict:
    """End-to-end cost of commands run from the shell, each in a fresh process.

    ``simulate``: ``casvoice simulate --preset glottis --duration 10 --json`` (1 s with
    ``quick``) after one warm-up run (compiled function cached), its best wall time beside
    the ``wall_s`` the engine reports in that same run; ``startup``: ``presets --json``,
    ``--help`` and ``stiffness --f1 100 --f2 105`` against the floor
    ``python -c "import casadi, numpy, scipy.linalg"``.
    """
    import json

    repeats = 1 if quick else repeats
    duration = 1.0 if quick else 10.0
    sim_argv = [
        "-m",
        "casvoice",
        "simulate",
        "--preset",
        "glottis",
        "--duration",
        f"{duration:g}",
        "--json",
    ]
    _time_process(sim_argv, 1)  # warm-up: build/compile or load the cached function
    shell_s, out = float("inf"), None
    for _ in range(repeats):
        s, text = _time_process(sim_argv, 1)
        if s < shell_s:
            shell_s, out = s, json.loads(text)
    simulate_row = {
        "command": "casvoice " + " ".join(sim_argv[2:]),
        "duration_s": duration,
        "shell_s": shell_s,
        "wall_s": out["wall_s"],
        "overhead_s": shell_s - out["wall_s"],
        "ratio": shell_s / out["wall_s"],
    }
    floor, _ = _time_process(FLOOR_ARGV, repeats + 1)
    startup = []
    for args in (["presets", "--json"], ["--help"], ["stiffness", "--f1", "100", "--f2", "105"]):
        s, _ = _time_process(["-m", "casvoice", *args], repeats + 1)
        startup.append({"command": "casvoice " + " ".join(args), "wall_s": s, "x_floor": s / floor})
    return {"simulate": simulate_row, "floor_s": floor, "startup": startup,
            "iaif": _bench_iaif(repeats, fit=not quick), "egg": _bench_egg(repeats, not quick)}


#: A real voice with its EGG (Praat's aaaa02, 0.6 s; tests/data/README.md): in a checkout.
EGG_EXCERPT = Path(__file__).resolve().parents[1] / "tests" / "data" / "aaaa02_excerpt.wav"


def _bench_egg(repeats: int, fit: bool = True) -> dict | None:
    """``casvoice iaif`` and ``casvoice fit`` on a real voice with its EGG channel (issue 17's
    targets: iaif ≤ 2 s on 3 s of it, fit ≤ 60 s on 0.5 s, 2 cores), in fresh processes;
    None outside a checkout (the excerpt ships with the tests, not the package)."""
    import json

    if not EGG_EXCERPT.exists():
        return None
    path = str(EGG_EXCERPT)
    argv = ["-m", "casvoice", "iaif", path, "--egg-channel", "1", "--json"]
    wall, _ = _time_process(argv, repeats)
    row = {"command": "casvoice iaif aaaa02_excerpt.wav --egg-channel 1 --json",
           "audio_s": 0.6, "wall_s": wall, "fit": None}
    if fit:
        argv = ["-m", "casvoice", "fit", path, "--start", "0", "--end", "0.5",
                "--egg-channel", "1", "--json"]
        fit_wall, fit_out = _time_process(argv, 1, (0, 3))
        res = json.loads(fit_out)
        row["fit"] = {"command": "casvoice fit aaaa02_excerpt.wav --start 0 --end 0.5 "
                                 "--egg-channel 1 --json", "wall_s": fit_wall,
                      "solver_s": res["seconds"], "verdict": res["verdict"]}
    return row


def _bench_iaif(repeats: int, fit: bool = True) -> dict:
    """``casvoice iaif FILE.wav --json`` on 3 s of a 50 kHz vowel (the issue's target: ≤ 2 s),
    in a fresh process, with QCP (the default) and with ``--method iaif --lip 0.99``. The vowel
    is the model's: ``feedforward``/oe, its radiated pressure (the mouth flow's derivative)
    on the engine's 50 kHz grid, 16-bit. Then ``casvoice fit`` on the same file (QCP, the
    issue's target: ≤ 2 min on 2 cores), once, unless ``fit`` is False."""
    import json
    import tempfile

    import numpy as np
    from scipy.io import wavfile

    sim = simulate(get_preset("feedforward"), duration=3.0)
    x = np.gradient(sim.mouth_flow, sim.dt)  # on the engine's grid: 50 kHz at Δt = 2e-5 s
    x = (0.8 * 32767 * x / np.max(np.abs(x))).astype(np.int16)
    with tempfile.TemporaryDirectory() as tmp:
        path = f"{tmp}/vowel50k.wav"
        wavfile.write(path, round(1 / sim.dt), x)
        argv = ["-m", "casvoice", "iaif", path, "--json"]
        wall, _ = _time_process(argv, repeats)
        iaif_wall, _ = _time_process([*argv, "--method", "iaif", "--lip", "0.99"], repeats)
        # the fit takes seconds to tens of seconds: once, whatever `repeats`
        row = {"command": "casvoice iaif vowel50k.wav --json", "audio_s": 3.0,
               "rate_hz": round(1 / sim.dt), "wall_s": wall, "iaif_wall_s": iaif_wall,
               "fit": None}
        if fit:
            # exit 3 would be a fit whose check failed, which the row reports
            argv = ["-m", "casvoice", "fit", path, "--json"]
            fit_wall, fit_out = _time_process(argv, 1, (0, 3))
            res = json.loads(fit_out)
            row["fit"] = {"command": "casvoice fit vowel50k.wav --json", "wall_s": fit_wall,
                          "solver_s": res["seconds"], "evaluations": res["evaluations"],
                          "check_passed": (res["check"] or {}).get("passed")}
    return row


def bench_orbits(quick: bool = False) -> dict:
    """Periodic orbits and continuation, warm (the functions built once before timing): a
    coupled orbit by Newton from a simulated guess (feedback, oe; the 0.4 s settling
    simulation included); one coupled map with its monodromy; the glottis' branch on the
    level section through the grazing in p_sub; a 100-point branch of the coupled model in
    the tube length (set 1; 3 steps with ``quick``)."""
    from .continuation.coupled_orbits import coupled_orbit
    from .continuation.level_section import continue_level_orbits

    model = get_preset("feedback")
    orbit = coupled_orbit(model)  # builds the SX pieces
    t0 = time.perf_counter()
    orbit = coupled_orbit(model)
    t_orbit = time.perf_counter() - t0
    t0 = time.perf_counter()
    orbit.section.map(orbit.s0)
    t_map = time.perf_counter() - t0
    lo = 700.0 if quick else 250.0
    continue_level_orbits("p_sub", 800.0, 790.0)  # builds and compiles
    t0 = time.perf_counter()
    branch, _ = continue_level_orbits("p_sub", 800.0, lo, ds=0.05, ds_max=0.2)
    t_branch = time.perf_counter() - t0
    # the coupled model in the tube length (set 1 from its longest tube), warm
    from .experiments.straight_tube import continue_tube_orbits

    steps = 3 if quick else 100
    t0 = time.perf_counter()
    tube, _ = continue_tube_orbits("set1", 0.71, 0.20, max_steps=steps)
    t_tube = time.perf_counter() - t0
    return {"coupled_orbit_s": t_orbit, "newton_iterations": orbit.iterations,
            "state_size": int(orbit.s0.size), "coupled_map_with_monodromy_s": t_map,
            "glottis_branch": {"from_pa": 800.0, "to_pa": lo, "points": len(branch.points),
                               "wall_s": t_branch,
                               "grazing_pa": [e.mu for e in branch.events_of("grazing")]},
            "tube_branch": {"set": "set1", "from_m": 0.71, "to_m": float(tube.points[-1].mu),
                            "points": len(tube.points), "wall_s": t_tube,
                            "events": [(e.kind, e.mu) for e in tube.events]}}


def bench_sweep(quick: bool = False) -> dict:
    """A straight-tube sweep (set 1, independent runs, the local pool) against the sum of its
    coupled simulations' own wall time (the issue's budget: at most 4×; below 1× when the
    pool's processes overlap the points)."""
    import tempfile

    from .experiments import straight_tube_sweep
    from .experiments.straight_tube import lengths_for

    lengths = lengths_for("set1", 8 if quick else None)
    with tempfile.TemporaryDirectory() as tmp:
        straight_tube_sweep("set1", lengths[:2], None, workers=1)  # warm: compile or load
        t0 = time.perf_counter()
        res = straight_tube_sweep("set1", lengths, f"{tmp}/s.jsonl")
        wall = time.perf_counter() - t0
    sim = sum(p.result["sim_wall_s"] for p in res.points if p.ok)
    return {"points": len(lengths), "workers": os.cpu_count(), "wall_s": wall,
            "simulation_s": sim, "ratio": wall / sim}


#: A fresh process that runs tube points of set 1 (argv: first, count, of the set's lengths)
#: one after the other, and prints how long the points took (its imports and compiled
#: functions not counted): the machine's own work unit for the scaling baseline.
_TUBE_POINTS = """
import sys, time
from casvoice.experiments.straight_tube import lengths_for, tube_point
import casvoice.engines.coupled as C, casvoice.engines.run as R
C.chunk_function("accurate", 101); R.chunk_function("accurate")
first, count, total = (int(a) for a in sys.argv[1:4])
lengths = lengths_for("set1", total)[first:first + count]
tube_point(length=float(lengths[0]), set_name="set1")  # its first run's one-off costs
t0 = time.perf_counter()
for L in lengths:
    tube_point(length=float(L), set_name="set1")
print(time.perf_counter() - t0)
"""


def _concurrently(argvs) -> tuple[float, list[str]]:
    """Wall time (s) of the processes ``python *argv`` for each of ``argvs``, all at once,
    and the last line each printed."""
    import os
    import subprocess
    import sys

    # one thread per numerical library in each, as a sweep's workers run (two processes of
    # two busy-waiting OpenBLAS threads each on two cores would measure the oversubscription)
    env = {**os.environ, **{k: os.environ.get(k, "1") for k in ("OMP_NUM_THREADS",
                                                                "OPENBLAS_NUM_THREADS",
                                                                "MKL_NUM_THREADS")}}
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, *a], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for a in argvs]
    last = []
    for pr, a in zip(procs, argvs):
        out, err = pr.communicate()
        if pr.returncode != 0:
            raise subprocess.CalledProcessError(pr.returncode, a, out, err)
        last.append((out.strip().splitlines() or [""])[-1])
    return time.perf_counter() - t0, last


#: Set 1's lengths in :func:`bench_workers`' sweep (5 mm apart over 0.20–0.71 m).
WORKER_POINTS = 104


def bench_workers(quick: bool = False, repeats: int | None = None,
                  points: int | None = None) -> dict:
    """How a sweep scales to two workers, beside how the machine itself scales on the same
    work. The baseline: the time one process takes to compute all the tubes' points against
    the slower of two processes computing half each at once (the points alone: no start-up,
    no function building; caches, memory bandwidth, a VM's neighbours all in it). The sweep:
    ``casvoice sweep --case set1`` with ``--workers 1`` against ``--workers 2``, end to end
    (fresh processes: imports, compiled functions, store and pool included). ``share``: the
    sweep's speedup over the machine's (the goal: ≥ 0.85). Each of the four times is the best
    of ``repeats`` (5; 1 with ``quick``), the four measured in turn in every round, so that
    a change in the host's load falls on all of them (one round's share moved from 0.64 to
    1.01 between two calls on a shared 2-core VM; best of 3, from 0.68 to 0.84).

    ``points``: set 1's lengths (default :data:`WORKER_POINTS`, 5 mm apart; 16 with
    ``quick``). Both sweeps also pay a start and an end no worker can share (Python, the
    imports, the store, the output: ``serial_s``, the 1-worker sweep's wall less the points'
    own time), which the baseline leaves out; ``share_bound`` estimates the share a pool
    that loses nothing else could reach (Amdahl's law; from best-of times, so a measured
    share can pass it by the noise), (s + P) / (s + P/m) / m with s = ``serial_s``, P the
    points' time in one process and m the machine's speedup. On the 52 tubes at 1 cm
    (~3 s of points, s ≈ 0.7 s) the bound is 0.84 where the machine scales 2.0×: there the
    goal of 0.85 cannot be met by any pool, so the default sweep is long enough (~6 s of
    points) for the start to be a tenth of it."""
    import tempfile

    from .experiments.straight_tube import lengths_for

    n = int(points) if points else (16 if quick else WORKER_POINTS)
    repeats = (1 if quick else 5) if repeats is None else int(repeats)
    half = n // 2
    lengths = lengths_for("set1", n)
    spec = f"{lengths[0]:g}:{lengths[-1]:g}:{n}"  # the same lengths as the baseline's
    times = {k: math.inf for k in ("one", "two", 1, 2)}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats):
            # the machine's scaling of the points' computation alone (no start-up, no build):
            # one process's points against the slower of two processes running half each
            one = float(_concurrently([["-c", _TUBE_POINTS, "0", str(n), str(n)]])[1][0])
            two = max(float(t) for t in _concurrently([
                ["-c", _TUBE_POINTS, "0", str(half), str(n)],
                ["-c", _TUBE_POINTS, str(half), str(n - half), str(n)]])[1])
            times["one"], times["two"] = min(times["one"], one), min(times["two"], two)
            for w in (1, 2):
                wall = _concurrently([["-m", "casvoice", "sweep", "--case", "set1", "--lengths",
                                       spec, "--workers", str(w), "--out",
                                       f"{tmp}/w{w}_{r}.jsonl", "--json"]])[0]
                times[w] = min(times[w], wall)
    machine_speedup, sweep_speedup = times["one"] / times["two"], times[1] / times[2]
    serial = max(times[1] - times["one"], 0.0)
    bound = (serial + times["one"]) / (serial + times["one"] / machine_speedup) / machine_speedup
    return {"points": n, "repeats": repeats, "one_process_s": times["one"],
            "two_processes_s": times["two"], "machine_speedup": machine_speedup,
            "sweep_1_worker_s": times[1], "sweep_2_workers_s": times[2],
            "sweep_speedup": sweep_speedup, "share": sweep_speedup / machine_speedup,
            "serial_s": serial, "share_bound": bound}


#: The map of the issue's speed goal (set 2's glottis, p_sub × tube length) and its goal (s).
MAP_AXES = ("p_sub=1000:2600", "length=0.18:0.45")
MAP_GOAL_S = 60.0


def _map_argv(count: int, workers: int, out: str, start_from: str = "neighbour") -> list[str]:
    x, y = (f"{a}:{count}" for a in MAP_AXES)
    return ["-m", "casvoice", "map", "--case", "set2", "--x", x, "--y", y, "--start-from",
            start_from, "--workers", str(workers), "--out", out, "--json"]


#: A fresh process that runs the small map (argv: points a side) neighbour-seeded on a dask
#: LocalCluster of 2 single-threaded worker processes and prints its wall time, the import
#: of dask and the cluster's start included; then the map's alone on the started cluster
#: (its workers' imports of casvoice in it, as a local pool's are in the pool's time); then
#: the map's alone on a cluster whose workers imported casvoice as they started (dask's
#: ``preload``, as docs/maps.md advises for a real cluster).
_DASK_MAP = """
import sys, time
t0 = time.perf_counter()
from distributed import Client, LocalCluster
from casvoice.experiments.regime_map import Axis, MapModel, regime_map
n = int(sys.argv[1])
OPTS = dict(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)


def timed_map(client):
    t = time.perf_counter()
    rmap = regime_map(MapModel(case="set2"), Axis("p_sub", 1000.0, 2600.0, n),
                      Axis("length", 0.18, 0.45, n), start_from="neighbour",
                      executor=client.get_executor())
    assert len(rmap.points) == n * n, rmap.failed[:1]
    return time.perf_counter() - t


if __name__ == "__main__":
    with LocalCluster(**OPTS) as cluster, Client(cluster) as client:
        bare = timed_map(client)
    total = time.perf_counter() - t0
    with LocalCluster(**OPTS, preload=["casvoice.experiments.regime_map"]) as cluster, \
            Client(cluster) as client:
        preloaded = timed_map(client)
    print(total, bare, preloaded)
"""


def bench_map(quick: bool = False) -> dict:
    """A coupled regime map end to end from the shell (a fresh process: imports, compiled
    functions loaded, pool, store): set 2's glottis over p_sub × tube length, 50 × 50
    (8 × 8 with ``quick``), each point seeded by its neighbour, 2 workers; beside it the same
    map's 12 × 12 corner (6 × 6) with 1 and 2 workers, for its share of the machine's own
    two-process speedup (:func:`bench_workers`' baseline, measured here again)."""
    import json
    import tempfile

    count, small = (8, 6) if quick else (50, 12)
    with tempfile.TemporaryDirectory() as tmp:
        _concurrently([_map_argv(2, 1, f"{tmp}/warm.jsonl")])  # compile or load, once
        wall, _ = _concurrently([_map_argv(count, 2, f"{tmp}/map.jsonl")])
        with open(f"{tmp}/map.jsonl", encoding="utf-8") as f:
            recs = [json.loads(line) for line in f][1:]
        per = {w: _concurrently([_map_argv(small, w, f"{tmp}/s{w}.jsonl")])[0] for w in (1, 2)}
    n = 16 if quick else 26
    one = float(_concurrently([["-c", _TUBE_POINTS, "0", str(n), str(n)]])[1][0])
    two = max(float(t) for t in _concurrently([
        ["-c", _TUBE_POINTS, "0", str(n // 2), str(n)],
        ["-c", _TUBE_POINTS, str(n // 2), str(n - n // 2), str(n)]])[1])
    try:  # the dask extra
        import distributed  # noqa: F401

        dask_s, dask_map_s, dask_pre_s = (
            float(v) for v in _concurrently([["-c", _DASK_MAP, str(small)]])[1][0].split())
    except ImportError:
        dask_s = dask_map_s = dask_pre_s = None
    point_s = sorted(r["wall_s"] for r in recs)
    speedup = per[1] / per[2]
    return {"grid": [count, count], "points": len(recs),
            "failed": sum(r["status"] != "ok" for r in recs), "workers": 2,
            "start_from": "neighbour", "wall_s": wall, "ms_per_point": 1e3 * wall / len(recs),
            "point_median_ms": 1e3 * point_s[len(point_s) // 2], "goal_s": MAP_GOAL_S,
            "small_grid": [small, small], "small_1_worker_s": per[1],
            "small_2_workers_s": per[2], "small_speedup": speedup,
            "machine_speedup": one / two, "share": speedup / (one / two),
            "small_dask_2_workers_s": dask_s, "small_dask_map_s": dask_map_s,
            # the map's scaling on a running cluster (a real one is up before the map), and
            # with the LocalCluster's start counted
            "dask_share": None if dask_s is None else per[1] / dask_map_s / (one / two),
            "dask_share_with_start": None if dask_s is None else per[1] / dask_s / (one / two),
            # on a cluster whose workers imported casvoice at their start (dask's preload)
            "small_dask_preloaded_map_s": dask_pre_s,
            "dask_share_preloaded": (None if dask_s is None
                                     else per[1] / dask_pre_s / (one / two))}


def format_table(result: dict) -> str:
    m = result["machine"]
    lines = [
        f"machine: {m['cpu']} ({m['cores']} cores), Python {m['python']}, CasADi {m['casadi']}"]
    if "glottis" in result:
        lines += [f"glottis alone, dt = {result['dt_s']:g} s",
                  f"  {'engine':50s} {'us/step':>9s} {'x real time':>12s} {'x NumPy':>9s} "
                  f"{'1 s takes':>10s}"]
    for r in result.get("glottis", ()):
        lines.append(
            f"  {r['engine']:50s} {r['us_per_step']:9.3f} {r['realtime_factor']:12.1f} "
            f"{r['speedup_vs_numpy']:9.1f} {1e3 / r['realtime_factor']:8.1f} ms"
        )
    if "first_run_s" in result:
        lines.append(
            "  first run (build + compile, or load from cache): "
            + ", ".join(f"{k} {v:.2f} s" for k, v in result["first_run_s"].items())
        )
    if "coupled" in result:
        c = result["coupled"]
        lines.append(f"coupled glottis + oe tract (feedback), dt = {result['dt_s']:g} s")
        lines.append(f"  {'engine':50s} {'us/step':>9s} {'x real time':>12s} {'x thesis':>9s} "
                     f"{'1 s takes':>10s}")
        for r in c["rows"]:
            lines.append(
                f"  {r['engine']:50s} {r['us_per_step']:9.3f} {r['realtime_factor']:12.1f} "
                f"{r.get('x_thesis', math.nan):9.2f} {1e3 / r['realtime_factor']:8.1f} ms"
            )
        lines.append(f"  the modal tract's basis (once per tract; runs of "
                     f"{MODAL_MIN_STEPS} steps or more take it by default): "
                     f"{c['modal_basis_ms']:.0f} ms")
        lr = c["long_run"]
        lines.append(
            f"  a {lr['duration_s']:g} s run in a fresh process: {lr['wall_s']:.2f} s (incl. start-up), "
            f"peak memory {lr['peak_rss_mb']:.0f} MB"
        )
    if "map" in result:
        mp = result["map"]
        g, sg = mp["grid"], mp["small_grid"]
        lines.append(f"coupled regime map, set 2, {g[0]} x {g[1]}, neighbour-seeded, "
                     f"{mp['workers']} workers, from the shell: {mp['wall_s']:.1f} s "
                     f"({mp['ms_per_point']:.0f} ms of wall time a point; one point takes "
                     f"{mp['point_median_ms']:.0f} ms, median; goal {mp['goal_s']:g} s for 50 x 50), {mp['failed']} failed")
        lines.append(f"  {sg[0]} x {sg[1]}: 1 worker {mp['small_1_worker_s']:.1f} s, 2 workers "
                     f"{mp['small_2_workers_s']:.1f} s: {mp['small_speedup']:.2f}x against the "
                     f"machine's {mp['machine_speedup']:.2f}x, share {mp['share']:.2f} (goal 0.85)")
        if mp.get("small_dask_2_workers_s") is not None:
            lines.append(f"  the same on a dask LocalCluster (2 worker processes): the map "
                         f"{mp['small_dask_map_s']:.1f} s, share {mp['dask_share']:.2f}; with "
                         f"dask's import and the cluster's start "
                         f"{mp['small_dask_2_workers_s']:.1f} s, share "
                         f"{mp['dask_share_with_start']:.2f}; on workers that imported "
                         f"casvoice at their start (preload) {mp['small_dask_preloaded_map_s']:.1f}"
                         f" s, share {mp['dask_share_preloaded']:.2f}")
        else:
            lines.append("  dask: not installed (pip install '.[dask]')")
    if "orbits" in result:
        o = result["orbits"]
        g = o["glottis_branch"]
        lines.append("periodic orbits and continuation (warm)")
        lines.append(f"  coupled orbit by Newton ({o['state_size']} states, "
                     f"{o['newton_iterations']} iterations): {o['coupled_orbit_s']:.2f} s; one "
                     f"map with its monodromy {o['coupled_map_with_monodromy_s']:.2f} s")
        lines.append(f"  glottis branch p_sub {g['from_pa']:g} -> {g['to_pa']:g} Pa on the level "
                     f"section: {g['points']} points in {g['wall_s']:.1f} s, grazing at "
                     + ", ".join(f"{v:.2f} Pa" for v in g["grazing_pa"]))
        tb = o["tube_branch"]
        lines.append(f"  coupled branch, {tb['set']}, tube length {tb['from_m']:g} -> "
                     f"{tb['to_m']:.4g} m: {tb['points']} points in {tb['wall_s']:.1f} s, "
                     f"{tb['wall_s'] / tb['points']:.2f} s a point (first orbit included), "
                     "events: "
                     + (", ".join(f"{k} at {v:.4f} m" for k, v in tb["events"]) or "none"))
    if "sweep" in result:
        w = result["sweep"]
        lines.append(f"straight-tube sweep, set 1, {w['points']} tubes on {w['workers']} workers: "
                     f"{w['wall_s']:.1f} s, {w['ratio']:.1f}x its simulations' "
                     f"{w['simulation_s']:.1f} s")
    if "workers" in result:
        w = result["workers"]
        lines.append(
            f"two workers, {w['points']} tubes of set 1: the machine itself "
            f"{w['machine_speedup']:.2f}x (the points in one process {w['one_process_s']:.1f} s,"
            f" in two at once {w['two_processes_s']:.1f} s); casvoice sweep end to end "
            f"{w['sweep_speedup']:.2f}x "
            f"({w['sweep_1_worker_s']:.1f} s with 1 worker, {w['sweep_2_workers_s']:.1f} s "
            f"with 2): {w['share']:.2f} of the machine's (Amdahl's bound for its "
            f"{w['serial_s']:.2f} s of start and end in one process: {w['share_bound']:.2f})")
    if "shell" in result:
        sh = result["shell"]
        r = sh["simulate"]
        lines.append("from the shell (fresh processes, best of the runs)")
        lines.append(
            f"  {r['command']}: {r['shell_s']:.2f} s end to end, engine wall_s "
            f"{r['wall_s']:.2f} s ({r['ratio']:.1f}x; start-up, analysis and output "
            f"{r['overhead_s']:.2f} s)"
        )
        lines.append(
            f"  start-up floor (python -c 'import casadi, numpy, scipy.linalg'): "
            f"{sh['floor_s']:.2f} s"
        )
        for row in sh["startup"]:
            lines.append(
                f"  {row['command']:42s} {row['wall_s']:6.2f} s  ({row['x_floor']:.2f}x the floor)"
            )
        ia = sh["iaif"]
        lines.append(f"  {ia['command']} ({ia['audio_s']:g} s at {ia['rate_hz'] / 1e3:g} kHz, "
                     f"the model's vowel): {ia['wall_s']:.2f} s (QCP, the default); with "
                     f"--method iaif --lip 0.99: {ia['iaif_wall_s']:.2f} s")
        fr = ia["fit"]
        if fr is not None:
            lines.append(f"  {fr['command']} (the same vowel; QCP, IPOPT and the check): "
                         f"{fr['wall_s']:.1f} s end to end, {fr['evaluations']} orbit "
                         f"evaluations, check {'passed' if fr['check_passed'] else 'FAILED'}")
        eg = sh.get("egg")
        if eg is not None:
            lines.append(f"  {eg['command']} (a real voice, {eg['audio_s']:g} s): "
                         f"{eg['wall_s']:.2f} s ({eg['wall_s'] / sh['floor_s']:.1f}x the floor)")
            if eg["fit"] is not None:
                lines.append(f"  {eg['fit']['command']}: {eg['fit']['wall_s']:.1f} s end to "
                             f"end ({eg['fit']['solver_s']:.1f} s in IPOPT); "
                             f"{eg['fit']['verdict']}")
    return "\n".join(lines)
