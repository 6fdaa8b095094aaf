"""``casvoice bench``: per-step cost and real-time factor of every engine."""

from __future__ import annotations

from ._common import emit


def register(sub) -> None:
    p = sub.add_parser("bench", help="per-step cost (µs) and real-time factor of each engine")
    p.add_argument(
        "--quick", action="store_true", help="short runs (a smoke test, noisier numbers)"
    )
    p.add_argument("--dt", type=float, default=2e-5, help="time step (s) [2e-5]")
    p.add_argument("--json", action="store_true")
    p.set_defaults(handler=_bench)


def _bench(args) -> int:
    from ..bench import bench_coupled, bench_glottis, format_table

    result = bench_glottis(quick=args.quick, dt=args.dt)
    result["coupled"] = bench_coupled(quick=args.quick, dt=args.dt)
    emit(result, args.json, format_table(result))
    return 0
