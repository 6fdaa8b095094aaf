"""``casvoice map``: a regime map over two parameters (issue 19 item 1).

``casvoice map --case set2 --x p_sub=1000:2600:50 --y length=0.18:0.45:50 --out m.jsonl
--plot m.png`` runs one simulation per grid point on a process pool
(:func:`casvoice.experiments.regime_map.regime_map`). Each finished point is appended to
``--out`` at once: an interrupted map keeps what it finished, and the same command again
runs only what is missing (``--retry-failed`` also reruns failed points); a file of another
grid, model or seeding is refused.

JSON contract (``--json``): ``{"model": {"case", "preset", "tract", "glottis_only",
"feedback", "fixed": {name: SI}, "n_elements"}, "x": {"name", "start", "stop", "count",
"unit"}, "y": {...}, "start_from": "independent"|"neighbour", "store": path|null,
"computed": int, "points": [{"x", "y" (the axes' units), "regime": str, "regime_k": int,
"regime_signal": str, "f0_hz": Hz, "f0_source": "openings"|"signal", "orbit_period_s": s,
"closes": bool, "open_quotient": 1, "min_dW1": m, "periods": int, "lyapunov": 1/s,
"lyapunov_spread": 1/s, "lyapunov_crossings": int, "lyapunov_method":
"section"|"tangent"|null, "section_level_m": m|null, "lyapunov_note": str|null, "F1": Hz, "length": m (a --case only)}, ...], "failed": [{"x",
"y", "type", "message"}, ...], "notes": [str, ...]}`` (points row by row, y outer; null
where a quantity does not apply) plus ``"plot"`` when written.

``--curves`` (a coupled model) adds ``"curves": [{"type": "grazing"|"fold"|"period-doubling"|"torus",
"period": k, "points": [[x, y], ...], "start": [x, y], "stops": [{"direction": -1|1,
"stopped": str, "message": str, "points": int}, ...], "marks": [{"name", "value", "point":
[x, y]}]}, ...]`` and ``"curves_from": [{"along": axis name, "at": SI, "period": k, "start":
SI, "branch_stopped": str, "branch_message": str, "events": [{"type", "value", "used"}],
"failed": [{"type", "start", "message"}]}, ...]`` (one per ``--curves-at`` value) and
``"curves_dt_s"`` (the curves' step, ``--curves-dt``, s): the
one-parameter branch of the orbit (period-k with ``--curves-period k``) along
``--curves-along`` (from its axis' START to STOP, or from ``--curves-start`` both ways) at
each ``--curves-at`` value on the other axis, and each grazing (min ΔW1 = ε), fold (a multiplier at +1),
period doubling (−1) and torus (a complex pair on the unit circle, Neimark–Sacker) it locates
(of the ``--curves-types`` asked for) continued in both parameters across the map
(:func:`casvoice.experiments.map_curves.bounding_curves`). A curve's ``stopped`` is
``range`` where it left the map (its last point on the edge), else the continuation's reason.
A curve that does not start, or stops before the map's edge, makes the exit status 3.

Every option and the grid's corners are checked before anything is run or written (exit 2);
points that fail as they run are recorded and the others computed, then the exit status is
3 and stderr names them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import ParameterError
from ..progress import ProgressBar
from ._common import (
    PLOT_SUFFIXES,
    LazyChoices,
    Outputs,
    check_output_path,
    emit,
    parse_assignments,
    save_figure,
    tube_cases,
)
from .glottis import check_number
from .sweep import MAX_WORKERS

#: The curve types ``--curves-types`` offers: those of
#: :data:`casvoice.continuation.bifurcation_curves.CURVE_TYPES` (written out here so that
#: building the parser loads no numerics; a test keeps the two equal).
CURVE_CHOICES = ("grazing", "fold", "period-doubling", "torus")

#: What a point's regime means (its outputs, with units, are in the "outputs:" section).
REGIME_HELP = (
    "A point is chaotic when its lyapunov exceeds its spread (a repeating signal too: a thin "
    "chaotic band); an irregular one quasi-periodic when |lyapunov| is within it."
)


def register(sub) -> None:
    p = sub.add_parser(
        "map",
        help="regime map over two parameters (regime, F0, OQ, Lyapunov exponent), resumable",
        description="A regime map: one simulation per point of a grid over two parameters, "
        "the glottis alone or coupled, on a process pool. " + REGIME_HELP,
    )
    case = p.add_argument("--case", default=None, metavar="CASE",
                          help="a straight-tube case (set1, set2): its glottis on its tube")
    case.choices = LazyChoices(tube_cases)
    p.add_argument("--preset", default=None,
                   help="a preset instead of --case (default glottis): a glottis preset alone "
                   "(or with --tract), or a coupled preset")
    p.add_argument("--tract", default=None, metavar="NAME",
                   help="couple a glottis preset to this bundled tract (oe)")
    p.add_argument("--x", required=True, metavar="NAME=START:STOP:COUNT",
                   help="the x axis: any parameter simulate --set accepts, or length (m), F1 "
                   "(Hz; tube length c/(4 F1)), Q (1; fold 2's masses / Q, springs x Q) or "
                   "mass_ratio (1; m2j = ratio m1j), SI units; COUNT defaults to 50")
    p.add_argument("--y", required=True, metavar="NAME=START:STOP:COUNT", help="the y axis")
    p.add_argument("--set", action="append", default=None, metavar="PARAM=VALUE",
                   help="fix another quantity (repeatable, SI units), e.g. --set length=0.3")
    p.add_argument("--glottis-only", action="store_true",
                   help="the glottis alone (with the flow constants of the tube or tract)")
    p.add_argument("--feedback", action=argparse.BooleanOptionalAction, default=True,
                   help="coupled: feed the tract's pressure back to the folds [--feedback]")
    p.add_argument("--start-from", choices=("independent", "neighbour"),
                   default="independent",
                   help="independent: every point from the default state; neighbour: each "
                   "point from its left neighbour's end state, a row's first point from the "
                   "row below's (the rows in parallel) [independent]")
    p.add_argument("--transient", type=float, default=0.3,
                   help="simulated time before the analysis, in s (0.3)")
    p.add_argument("--seeded-transient", type=float, default=None, metavar="S",
                   help="with --start-from neighbour: the transient of a point seeded by its "
                   "neighbour, in s (0.08)")
    p.add_argument("--window", type=float, default=0.05,
                   help="analysed time in s, at least; also at least 20 periods, and for a "
                   "coupled model the tangent run's 25 (0.05)")
    p.add_argument("--periods", type=int, default=20,
                   help="crossings of the Lyapunov estimate, at least 20 (20)")
    p.add_argument("--dt", type=float, default=2e-5, help="time step in s (2e-5)")
    p.add_argument("--elements", type=int, default=100, help="FEM elements N (100)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes computing points, this one included (default: the CPU "
                   "count; 1: only this one)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.jsonl",
                   help="keep every finished point here; rerunning resumes from it")
    p.add_argument("--retry-failed", action="store_true", help="rerun failed points")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="the map: regimes coloured, F0 contours (Hz), failed points marked")
    p.add_argument("--curves", action="store_true",
                   help="coupled: the bounding curves (grazing, fold, period doubling, torus) "
                   "continued in both parameters from the events of a one-parameter branch, "
                   "in the JSON and drawn over --plot (after the map, in this process)")
    p.add_argument("--curves-along", choices=("x", "y"), default="y",
                   help="the axis the one-parameter branch runs along, from its START to its "
                   "STOP [y]")
    p.add_argument("--curves-at", type=_floats, default=None, metavar="VALUE[,VALUE...]",
                   help="the other axis' value on that branch (SI); several: one branch at "
                   "each, an event already on an earlier one's curve not continued again "
                   "[its middle]")
    p.add_argument("--curves-stop-after", choices=CURVE_CHOICES, default=None, metavar="TYPE",
                   help="end that branch at its first event of TYPE (grazing, fold, "
                   "period-doubling, torus), e.g. fold: where a locked branch ends [the whole "
                   "axis]")
    p.add_argument("--curves-types", type=_curve_types, default=CURVE_CHOICES,
                   metavar="TYPE[,TYPE...]",
                   help="continue only these curves' types (a curve across a map takes a "
                   "minute or more: a torus point costs nine monodromies per Newton "
                   "iteration) [all: "
                   + ",".join(CURVE_CHOICES) + "]")
    p.add_argument("--curves-period", type=int, default=1, metavar="K",
                   help="follow a period-K orbit (K crossings of the section a period, a "
                   "fixed point of P^K) and continue its curves, e.g. 2 for a period-2 "
                   "region; give --curves-start inside that region [1]")
    p.add_argument("--curves-start", type=float, default=None, metavar="VALUE",
                   help="start the branch here on its axis (SI, inside it) and follow it both "
                   "ways, to the axis' START and to its STOP [the axis' START, one way]")
    p.add_argument("--curves-dt", type=float, default=None, metavar="S",
                   help="the curves' time step in s: where an orbit's contact is shallow its "
                   "multipliers carry ~1 %% of discretisation error at 2e-5 s, which stalls a "
                   "torus curve (set 1's period-2 torus from 900 Pa: at 887.5 Pa with 2e-5, "
                   "863 Pa with 1e-5) [--dt]")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_map)


def _map(args) -> int:
    from ..experiments.regime_map import (
        SEEDED_TRANSIENT,
        Axis,
        MapModel,
        check_map,
        regime_map,
    )

    x, y = Axis.parse(args.x, "--x"), Axis.parse(args.y, "--y")
    check_number(args.transient, "--transient", "s", 0.0, None, lo_open=True)
    if args.seeded_transient is None:
        args.seeded_transient = SEEDED_TRANSIENT
    elif args.start_from != "neighbour":
        raise ParameterError("--seeded-transient needs --start-from neighbour")
    check_number(args.seeded_transient, "--seeded-transient", "s", 0.0, None, lo_open=True)
    check_number(args.window, "--window", "s", 0.0, None, lo_open=True)
    check_number(args.dt, "--dt", "s", 0.0,
                 min(args.transient, args.seeded_transient, args.window), lo_open=True,
                 hi_open=True, why="a step, shorter than the transients and the window")
    if args.periods < 20:
        raise ParameterError(f"--periods {args.periods} must be at least 20 crossings")
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise ParameterError(f"--workers {args.workers} must lie in [1, {MAX_WORKERS}] "
                             "processes")
    if not 2 <= args.elements <= 1000:
        raise ParameterError(f"--elements {args.elements} must lie in [2, 1000] FEM elements")
    model = MapModel(case=args.case, preset=args.preset, tract=args.tract,
                     glottis_only=args.glottis_only, feedback=args.feedback,
                     fixed=parse_assignments(args.set), n_elements=args.elements)
    if not model.coupled and not args.feedback and not args.glottis_only:
        raise ParameterError("--no-feedback needs a coupled model (--case, --tract or a "
                             "coupled preset); the glottis alone has no tract to feed back")
    check_map(model, x, y)  # the grid against the model: before any file
    curves_at = None
    if args.curves:
        from ..experiments.map_curves import check_curves

        curves_at = [check_curves(model, x, y, args.curves_along, v, args.curves_types,
                                  returns=args.curves_period, start=args.curves_start)
                     for v in (args.curves_at or [None])]
    elif (args.curves_at is not None or args.curves_stop_after is not None
          or args.curves_types != CURVE_CHOICES or args.curves_period != 1
          or args.curves_start is not None or args.curves_dt is not None):
        raise ParameterError("--curves-at, --curves-stop-after, --curves-types, "
                             "--curves-period, --curves-start and --curves-dt need --curves")
    curves_dt = args.dt if args.curves_dt is None else args.curves_dt
    check_number(curves_dt, "--curves-dt", "s", 0.0, args.window, lo_open=True, hi_open=True,
                 why="a step, shorter than the window")
    if args.out is not None:  # append-only: every finished point is kept as it comes
        check_output_path(args.out, "--out", (".jsonl",))
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    notes = []
    rmap = regime_map(model, x, y, args.out, start_from=args.start_from,
                      transient=args.transient, seeded_transient=args.seeded_transient,
                      window=args.window, dt=args.dt,
                      periods=args.periods, workers=args.workers,
                      retry_failed=args.retry_failed, progress=ProgressBar())
    points = [_public(r) for r in rmap.points]
    failed = [{"x": p.point["x"], "y": p.point["y"], **p.error} for p in rmap.failed]
    failed_note = None
    if failed:
        where = f"; they are kept in {args.out}" if args.out else ""
        failed_note = (f"{len(failed)} point(s) failed: "
                       + ", ".join(f"({f['x']:g}, {f['y']:g})" for f in failed)
                       + f"{where}; --retry-failed reruns them")
        notes.append(failed_note)
    out = {"model": model.to_json(), "x": x.to_json(), "y": y.to_json(),
           "start_from": args.start_from, "store": None if args.out is None else str(args.out),
           "computed": rmap.computed, "points": points, "failed": failed}
    curve_lines = None  # one MapCurves per --curves-at value
    if args.curves:
        from ..experiments.map_curves import bounding_curves

        other = y.name if args.curves_along == "x" else x.name
        curve_lines = []
        for at in curves_at:
            curve_lines.append(bounding_curves(
                model, x, y, along=args.curves_along, at=at, dt=curves_dt,
                stop_after=args.curves_stop_after, types=args.curves_types,
                marks=[(other, v) for v in curves_at if v != at],
                earlier=[c for line in curve_lines for c in line.curves],
                returns=args.curves_period, start=args.curves_start))
        out["curves"] = [c for line in curve_lines for c in line.to_json()]
        out["curves_from"] = [line.summary() for line in curve_lines]
        out["curves_dt_s"] = curves_dt
        for line in curve_lines:
            notes += _curve_notes(line)
    title = (f"regime map, {model.describe()}"
             + "".join(f", {k} = {v:g}" for k, v in model.fixed.items()))
    with outputs:
        if args.plot is not None and (points or failed):
            from .. import plots

            fig = plots.regime_map(rmap, title)
            if curve_lines is not None:
                plots.draw_curves(fig.axes[0], out["curves"])
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    out["notes"] = notes
    lines = [f"{title}: {x.count} x {y.count} points, {rmap.computed} computed now, "
             f"{len(failed)} failed" + (f", kept in {args.out}" if args.out else "")]
    lines.append(f"  {x.name + ' (' + x.unit + ')':>14s} {y.name + ' (' + y.unit + ')':>14s} "
                 f"{'F0 (Hz)':>8s} {'OQ':>6s} {'lyap (1/s)':>18s}  regime")
    for r in points:
        lam = ("n/a" if r["lyapunov"] is None
               else f"{r['lyapunov']:.3g} ± {r['lyapunov_spread']:.2g}")
        regime = r["regime"] + (f" (k = {r['regime_k']})" if r["regime"] == "period-k" else "")
        lines.append(f"  {r['x']:14.6g} {r['y']:14.6g} {_fmt(r['f0_hz'], '8.2f')} "
                     f"{_fmt(r['open_quotient'], '6.3f')} {lam:>18s}  {regime}")
    lines += [f"  {f['x']:14.6g} {f['y']:14.6g} failed: {f['type']}: {f['message']}"
              for f in failed]
    for c in out.get("curves", []):
        ends = ", ".join(f"{st['stopped']}" for st in c["stops"])
        kind = c["type"] + (f" (period-{c['period']})" if c.get("period", 1) > 1 else "")
        lines.append(f"  curve {kind}: {len(c['points'])} points from ({c['start'][0]:g}, "
                     f"{c['start'][1]:g}); ends: {ends}")
    lines += [f"wrote {out['plot']}"] if "plot" in out else []
    lines += [f"note: {n}" for n in notes]
    emit(out, args.json, "\n".join(lines))
    if failed:
        print(f"casvoice map: {failed_note}", file=sys.stderr)
    short = [n for line in curve_lines or [] for n in _curve_notes(line)]
    if short:
        print(f"casvoice map: --curves: {'; '.join(short)}", file=sys.stderr)
        return 3
    return 3 if failed else 0


def _curve_notes(curves) -> list[str]:
    """What went short in ``--curves``: curves that did not start, or stopped before the
    map's edge, and a branch that found no event."""
    notes = [f"the {f['type']} curve from ({f['start'][0]:g}, {f['start'][1]:g}) did not "
             f"start: {f['message']}" for f in curves.failed]
    for c in curves.curves:
        for st in c.stops:
            if st["stopped"] != "range":
                notes.append(f"the {c.type} curve from ({c.start[0]:g}, {c.start[1]:g}) "
                             f"stopped inside the map ({st['stopped']}): {st['message']}")
    if curves.branch_stopped == "error":
        notes.append(curves.branch_message)
    return notes


def _floats(text: str) -> list[float]:
    """``--curves-at 1500,1800`` → [1500.0, 1800.0]."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give numbers separated by commas (SI)") \
            from None
    if not values:
        raise argparse.ArgumentTypeError("give at least one value")
    return values


def _curve_types(text: str) -> tuple:
    """``--curves-types fold,torus`` → ("fold", "torus"), each one of CURVE_CHOICES."""
    types = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in types if t not in CURVE_CHOICES]
    if unknown or not types:
        raise argparse.ArgumentTypeError(
            f"{', '.join(unknown) or '(none)'}: choose from {', '.join(CURVE_CHOICES)}")
    return types


def _public(r: dict) -> dict:
    """A point for the JSON output: the end state stays in the store."""
    return {k: v for k, v in r.items() if k != "end_state"}


def _fmt(v, spec: str) -> str:
    width = int(spec.split(".")[0] or 0)
    return f"{'n/a':>{width}s}" if v is None or v != v else format(v, spec)
