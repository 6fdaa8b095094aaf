"""``casvoice bench``: per-step cost and real-time factor of every engine, and the
end-to-end cost of commands run from the shell (start-up included).

JSON contract (``--json``): ``{"machine": {...}, "dt_s": s, "glottis": [{"engine": str,
"steps": int, "wall_s": s, "us_per_step": µs, "realtime_factor": 1, "speedup_vs_numpy": 1},
...], "first_run_s": {label: s}, "coupled": {"rows": [{..., "x_thesis": 1}, ...] (thesis; accurate with the nodal, then the
modal tract), "modal_basis_ms": ms, "long_run": {...}}, "shell":
{"simulate": {"command": str, "duration_s": s, "shell_s": s, "wall_s": s, "overhead_s": s,
"ratio": 1}, "floor_s": s, "startup": [{"command": str, "wall_s": s, "x_floor": 1}, ...],
"iaif": {"command": str, "audio_s": s, "rate_hz": Hz, "wall_s": s}},
"orbits": {"coupled_orbit_s": s, "newton_iterations": int, "state_size": int,
"coupled_map_with_monodromy_s": s, "glottis_branch": {"from_pa", "to_pa", "points",
"wall_s", "grazing_pa": [Pa]}, "tube_branch": {"set", "from_m", "to_m", "points",
"wall_s", "events": [[kind, m], ...]}}, "sweep": {"points", "workers", "wall_s", "simulation_s",
"ratio"}, "map": {"grid": [nx, ny], "points", "failed", "workers", "start_from", "wall_s",
"ms_per_point", "point_median_ms", "goal_s", "small_grid", "small_1_worker_s",
"small_2_workers_s", "small_speedup", "machine_speedup", "share", "small_dask_2_workers_s":
s|null (dask's import and the cluster's start included), "small_dask_map_s": s|null (the map
alone on the started cluster), "dask_share": 1|null (of the map alone),
"dask_share_with_start": 1|null}, "workers": {"points", "repeats", "one_process_s",
"two_processes_s", "machine_speedup", "sweep_1_worker_s", "sweep_2_workers_s",
"sweep_speedup", "share", "serial_s", "share_bound"}}`` (``shell`` and ``map``
absent with ``--no-shell``).
"""

from __future__ import annotations

from ._common import emit


def register(sub) -> None:
    p = sub.add_parser("bench", help="per-step cost (µs) and real-time factor of each engine")
    p.add_argument(
        "--quick", action="store_true", help="short runs (a smoke test, noisier numbers)"
    )
    p.add_argument("--dt", type=float, default=2e-5, help="time step (s) [2e-5]")
    p.add_argument(
        "--no-shell",
        action="store_true",
        help="skip the end-to-end timings of commands in fresh processes",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=_bench)


def _bench(args) -> int:
    from ..bench import (
        bench_coupled,
        bench_glottis,
        bench_map,
        bench_orbits,
        bench_shell,
        bench_sweep,
        bench_workers,
        format_table,
    )

    result = bench_glottis(quick=args.quick, dt=args.dt)
    result["coupled"] = bench_coupled(quick=args.quick, dt=args.dt)
    result["orbits"] = bench_orbits(quick=args.quick)
    result["sweep"] = bench_sweep(quick=args.quick)
    result["workers"] = bench_workers(quick=args.quick)
    if not args.no_shell:
        result["shell"] = bench_shell(quick=args.quick)
        result["map"] = bench_map(quick=args.quick)
    emit(result, args.json, format_table(result))
    return 0
