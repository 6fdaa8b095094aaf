"""Benchmarks: per-step cost and real-time factor of every engine, measured in one run.

``casvoice bench`` prints them; ``benchmarks/bench_glottis.py`` runs the same function.
Each figure is the best of ``repeats`` warm runs (compilation and caching excluded; the
one-off build time is reported separately).
"""

from __future__ import annotations

import os
import platform
import time

import casadi as ca

from .engines import simulate
from .engines.reference import simulate_reference
from .parameters import get_preset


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
        t, _, _ = simulate_reference(preset.parameters, d, dt)
        walls.append(time.perf_counter() - t0)
    rows.append(_row("thesis, NumPy oracle", len(t) - 1, min(walls), t[-1]))
    oracle = rows[-1]["us_per_step"]
    for r in rows:
        r["speedup_vs_numpy"] = oracle / r["us_per_step"]
    return {"machine": machine(), "dt_s": dt, "glottis": rows, "first_run_s": builds}


_PEAK_SCRIPT = """
import resource, sys, time
from casvoice.coupled import coupled_presets
from casvoice.engines.coupled import simulate_coupled
t = time.perf_counter()
sim = simulate_coupled(coupled_presets()["feedback"], duration=float(sys.argv[1]))
print(time.perf_counter() - t, sim.steps, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def bench_coupled(quick: bool = False, repeats: int = 3, dt: float = 2e-5) -> dict:
    """Coupled model (oe tract, N = 100, feedback): µs/step and the peak memory of a long run.

    The peak resident memory is measured in a fresh process running the whole simulation
    (10 s, or 1 s with ``quick``), including Python, CasADi and the returned signals.
    """
    import subprocess
    import sys

    from .coupled import coupled_presets
    from .engines.coupled import simulate_coupled

    model = coupled_presets()["feedback"]
    rows = []
    d = 0.2 if quick else 1.0
    for scheme in ("thesis", "accurate"):
        simulate_coupled(model, duration=0.01, dt=dt, scheme=scheme)  # build/compile or load
        best = min((simulate_coupled(model, duration=d, dt=dt, scheme=scheme) for _ in range(repeats)),
                   key=lambda s: s.wall_s)
        rows.append(_row(f"coupled {scheme}, compiled C, N = {model.n_elements}", best.steps,
                         best.wall_s, best.duration))
    long = 1.0 if quick else 10.0
    out = subprocess.run([sys.executable, "-c", _PEAK_SCRIPT, str(long)], capture_output=True,
                         text=True, check=True).stdout.split()
    wall, steps, rss_kb = float(out[0]), int(out[1]), int(out[2])
    return {"rows": rows, "long_run": {"duration_s": long, "wall_s": wall, "steps": steps,
                                       "peak_rss_mb": rss_kb / 1024}}


def format_table(result: dict) -> str:
    m = result["machine"]
    lines = [
        f"machine: {m['cpu']} ({m['cores']} cores), Python {m['python']}, CasADi {m['casadi']}",
        f"glottis alone, dt = {result['dt_s']:g} s",
        f"  {'engine':42s} {'us/step':>9s} {'x real time':>12s} {'x NumPy':>9s} {'1 s takes':>10s}",
    ]
    for r in result["glottis"]:
        lines.append(
            f"  {r['engine']:42s} {r['us_per_step']:9.3f} {r['realtime_factor']:12.1f} "
            f"{r['speedup_vs_numpy']:9.1f} {1e3 / r['realtime_factor']:8.1f} ms"
        )
    lines.append(
        "  first run (build + compile, or load from cache): "
        + ", ".join(f"{k} {v:.2f} s" for k, v in result["first_run_s"].items())
    )
    if "coupled" in result:
        c = result["coupled"]
        lines.append(f"coupled glottis + oe tract (feedback), dt = {result['dt_s']:g} s")
        for r in c["rows"]:
            lines.append(
                f"  {r['engine']:42s} {r['us_per_step']:9.3f} {r['realtime_factor']:12.1f} "
                f"{'':>9s} {1e3 / r['realtime_factor']:8.1f} ms"
            )
        lr = c["long_run"]
        lines.append(
            f"  a {lr['duration_s']:g} s run in a fresh process: {lr['wall_s']:.2f} s (incl. start-up), "
            f"peak memory {lr['peak_rss_mb']:.0f} MB"
        )
    return "\n".join(lines)
