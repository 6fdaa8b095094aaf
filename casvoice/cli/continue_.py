"""``casvoice continue``: a branch of periodic orbits by pseudo-arclength continuation.

``casvoice continue --preset glottis --parameter p_sub --from 800 --to 250 --out b.jsonl
--plot b.png`` follows the glottis' orbit on the level section ΔW1 = L (which exists whether
or not the glottis closes) through the grazing, with the located events.

``casvoice continue --set set1 --from 0.71 --to 0.20 --out b.jsonl --plot b.png
[--sweep set1.jsonl --sweep set1.forward.jsonl ...]`` follows the coupled model's orbit (the
glottis, its flow and the whole tract) of the straight-tube experiment in the tube length,
or in a glottis parameter at a fixed ``--length`` (``--parameter p_sub``), and plots it over
the sweeps' simulated points. ∂P/∂(parameter) is a central finite difference there (the
geometry is built in NumPy); the rest is AD.

``--out FILE.jsonl`` is the branch's store (:mod:`casvoice.continuation.branch_store`):
every point is appended as soon as it is found, with what a restart needs (the orbit's
state, the tangent, the next step size), under a lock (a second run on the file is refused).
A rerun of the same problem (the header names it: model, parameter, start, direction, fixed
parameters, level and steps) resumes from the last point and gives the branch an unbroken
run gives; a rerun with another ``--to`` extends the branch or reports it up to the new
end (the file keeps everything it holds); a file of another problem, or not a branch file,
is refused by name and left as it is; ``--restart`` starts the file afresh. Every argument
is checked before the file is touched; a symbolic link is refused as ``--out``.

JSON contract (``--json``): ``{"preset": str, "parameter": str, "level_m": m, "stopped": str,
"message": str, "points": [{"value": float, "f0_hz": Hz, "stable": bool, "closes": bool,
"min_dW1": m, "multipliers_abs": [6 floats], "regime": "periodic"|"periodic-no-closure",
"label": str|null}, ...], "events": [{"type": str, "value": float, "converged": bool}, ...]}``
plus ``"out"``/``"plot"`` paths when written. With ``--set``, ``"set"`` replaces ``"preset"``,
each point also has ``length`` (m), ``F1`` (Hz, the tube's first resonance, Dirichlet
mouth), ``periods_s`` and ``branch`` ("period-1", or "period-2 from L" for the doubled
branches of ``--doubled``, whose points have regime "period-2", F0 = 2/(T1 + T2) and the
multipliers of P∘P), each event ``length``, ``F1``, ``f0_hz`` and ``branch``; with
``--doubled``, ``"doubled": [{"from", "stopped", "message"}, ...]``; ``"resumed"``: the
points read from ``--out`` (0 for a new branch). Exit status (the table of ``casvoice
--help``): 0 when the branch reached ``--to``; 3 when it stopped before (the corrector failed
down to the smallest step, e.g. where the parameter leaves the model's domain; --max-steps):
the points found are printed and kept in ``--out``, and one line on stderr says why; 130
when interrupted, the points kept; 2 for bad arguments, nothing touched.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import CasvoiceError, ParameterError
from ._common import PLOT_SUFFIXES, Outputs, check_output_path, emit, parse_assignments, save_figure


def register(sub) -> None:
    p = sub.add_parser(
        "continue",
        help="follow a branch of periodic orbits in a parameter (glottis, or coupled with --set)",
        description="Pseudo-arclength continuation of periodic orbits on the level section "
        "ΔW1 = L (through grazings), with folds, period doublings, tori and grazings located: "
        "the glottis' (--preset) or, with --set, the straight-tube coupled model's in the tube "
        "length or a glottis parameter.",
    )
    p.add_argument("--preset", default="glottis", help="glottis preset (default glottis)")
    p.add_argument("--set", dest="tube_set", default=None, metavar="SET",
                   help="a straight-tube set (set1, set2): the coupled model of spec §6")
    p.add_argument("--parameter", default=None,
                   help="the parameter to continue in [p_sub; with --set: length]")
    p.add_argument("--length", type=float, default=None,
                   help="with --set and a glottis --parameter: the tube length (m)")
    p.add_argument("--mouth-area", type=float, default=None,
                   help="with --set: the tube's mouth area (m², default the spec's 3.5e-5)")
    p.add_argument("--inlet-length", type=float, default=None,
                   help="with --set: the length of the tube's inlet at A(0) (m)")
    p.add_argument("--sweep", action="append", type=Path, default=None, metavar="FILE.jsonl",
                   help="with --set: a casvoice sweep file to draw under the branch "
                   "(repeatable: independent and carried)")
    p.add_argument("--from", dest="start", type=float, required=True, help="start value (SI)")
    p.add_argument("--to", dest="stop", type=float, required=True, help="end value (SI)")
    p.add_argument("--assign", action="append", metavar="PARAM=VALUE",
                   help="fix another parameter of the preset (repeatable)")
    p.add_argument("--level", type=float, default=None,
                   help="section level L in m (default: the mid-range of ΔW1 at the start)")
    p.add_argument("--ds", type=float, default=None,
                   help="first relative arclength step [0.05; with --set 0.02]")
    p.add_argument("--ds-max", type=float, default=None,
                   help="largest relative step [0.2; with --set 0.05]")
    p.add_argument("--max-steps", type=int, default=200, help="most steps [200]")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.jsonl",
                   help="the branch's store: every point appended as it is found; a rerun "
                   "resumes from it")
    p.add_argument("--restart", action="store_true",
                   help="with --out: start the branch file afresh instead of resuming it")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="F0 and |λ| along the branch, stable solid, unstable dashed, events")
    p.add_argument("--doubled", action="store_true",
                   help="with --set: switch onto the period-2 branch at each period doubling "
                   "found and continue it too")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_continue)


def _check_numbers(args) -> None:
    """Every numeric option finite and within its bounds, with its unit."""
    for name, value in (("--from", args.start), ("--to", args.stop), ("--level", args.level),
                        ("--ds", args.ds), ("--ds-max", args.ds_max),
                        ("--length", args.length), ("--mouth-area", args.mouth_area),
                        ("--inlet-length", args.inlet_length)):
        if value is not None and not math.isfinite(value):
            raise ParameterError(f"{name} must be a finite number, got {value}")
    for name, value in (("--ds", args.ds), ("--ds-max", args.ds_max), ("--level", args.level),
                        ("--length", args.length), ("--mouth-area", args.mouth_area)):
        if value is not None and not value > 0:
            raise ParameterError(f"{name} must be positive, got {value:g}")
    if args.ds is not None and args.ds_max is not None and args.ds > args.ds_max:
        raise ParameterError(f"--ds {args.ds:g} exceeds --ds-max {args.ds_max:g}")
    if not 1 <= args.max_steps <= 100_000:
        raise ParameterError(f"--max-steps must lie in 1 … 100000, got {args.max_steps}")
    if args.start == args.stop:
        raise ParameterError("--from and --to must differ")


def _check_out(args, inputs=()) -> None:
    """``--out``: a .jsonl file that can be written, no symbolic link, none of the
    ``inputs`` (pairs (path, option))."""
    if args.out is None:
        if args.restart:
            raise ParameterError("--restart needs --out (the branch file to start afresh)")
        return
    check_output_path(args.out, "--out", (".jsonl",), inputs=inputs)


def _open_store(args, meta: dict):
    """The branch store of ``--out`` (None without it), opened after every check."""
    if args.out is None:
        return None
    from ..continuation.branch_store import BranchStore

    return BranchStore(args.out, meta, replace=args.restart)


def _finish(branch_stopped: str, message: str, rows: list, out_path) -> int:
    """The exit status of a branch that ended with ``branch_stopped`` (and a line on stderr
    when it did not reach --to)."""
    if branch_stopped == "range":
        return 0
    where = f" at {rows[-1]['value']:.6g}" if rows else ""
    kept = (f"; the {len(rows)} points found are kept in {out_path}" if out_path
            else f"; the {len(rows)} points found are printed (--out keeps them)")
    if branch_stopped == "interrupted":
        again = "; rerun to resume" if out_path else ""
        print(f"casvoice continue: interrupted{where}{kept}{again}", file=sys.stderr)
        return 130
    print(f"casvoice continue: the continuation stopped{where} before --to ({branch_stopped}): "
          f"{message}{kept}", file=sys.stderr)
    return 3


def _events_of(rows: list, extra=None) -> list:
    """The located events, from the labelled points."""
    events = []
    for r in rows:
        if r.get("label"):
            e = {"type": r["label"], "value": r["value"],
                 "converged": r.get("converged") is not False}
            if extra is not None:
                e.update(extra(r))
            events.append(e)
    return events


def _continue(args) -> int:
    import numpy as np

    from ..continuation.arclength import Restart
    from ..continuation.branch_store import printed
    from ..continuation.level_section import continue_level_orbits, level_map
    from ..parameters import GlottisParameters
    from ..presets import get_preset, is_coupled

    if args.tube_set is not None:
        return _continue_tube(args)
    for flag in ("length", "mouth_area", "inlet_length", "sweep"):
        if getattr(args, flag) is not None:
            raise ParameterError(f"--{flag.replace('_', '-')} needs --set")
    if args.doubled:
        raise ParameterError("--doubled needs --set")
    args.parameter = args.parameter or "p_sub"
    args.ds = 0.05 if args.ds is None else args.ds
    args.ds_max = 0.2 if args.ds_max is None else args.ds_max
    _check_numbers(args)
    if is_coupled(args.preset):
        raise ParameterError(f"{args.preset!r} couples the glottis to a tract; casvoice continue "
                             "follows the glottis alone: use glottis, glottis-asym or glottis-stiff")
    if args.parameter not in GlottisParameters.names():
        raise ParameterError(f"unknown parameter {args.parameter!r}; choose one of "
                             f"{', '.join(GlottisParameters.names())}")
    assigned = parse_assignments(args.assign)
    params = get_preset(args.preset).parameters.with_(**assigned)
    params.with_(**{args.parameter: args.start}).validated()  # the start in the domain
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    outputs.add(args.out, "--out", (".jsonl",))
    _check_out(args)
    meta = {"model": "glottis", "preset": args.preset, "parameter": args.parameter,
            "from": args.start, "direction": 1 if args.stop > args.start else -1,
            "assign": {k: assigned[k] for k in sorted(assigned)}, "level": args.level,
            "ds": args.ds, "ds_max": args.ds_max}
    eps = params.eps
    store = _open_store(args, meta)
    try:
        plan = None if store is None else store.plan("period-1", args.start, args.stop)
        rows = [] if plan is None else list(plan.rows)
        resumed = len(rows)
        level_box = {}

        def on_point(pt):
            p = params.with_(**{args.parameter: float(pt.mu)})
            m = level_map(pt.x, p, level_box["level"])
            restart = pt.restart
            row = {
                "value": float(pt.mu),
                "f0_hz": 1.0 / m.period,
                "stable": bool(pt.stable),
                "closes": bool(m.min_dW1 <= eps),
                "min_dW1": m.min_dW1,
                "multipliers_abs": [float(a) for a in np.abs(pt.multipliers[:6])],
                "regime": "periodic" if m.min_dW1 <= eps else "periodic-no-closure",
                "label": pt.label,
                "converged": pt.converged,
                "x": [float(v) for v in pt.x],
                "restart": None if restart is None
                else {**restart.to_json(), "level": level_box["level"]},
            }
            rows.append(row)
            if store is not None:
                store.add_point("period-1", row)

        if plan is not None and plan.done:
            stopped, message = plan.stopped, plan.message
            level = next(r["restart"]["level"] for r in reversed(rows) if r.get("restart"))
        else:
            restart = None
            if plan is not None and plan.restart is not None:
                restart = Restart.from_json(plan.restart)
                level_box["level"] = plan.restart["level"]
                store.expect("period-1", plan.pending)
            elif args.level is None:
                # the level is fixed by the first orbit (the mid-range of its ΔW1)
                from ..continuation import level_section as LS
                from ..engines import simulate

                sim = simulate(params.with_(**{args.parameter: args.start}), duration=0.3,
                               scheme="accurate")
                level_box["level"] = LS._level_for(sim, 0.15)
            else:
                level_box["level"] = args.level
            branch, level = continue_level_orbits(
                args.parameter, args.start, args.stop, params, level=level_box["level"],
                ds=args.ds, ds_max=args.ds_max, max_steps=args.max_steps, on_point=on_point,
                restart=restart)
            stopped, message = branch.stopped, branch.message
            if store is not None and stopped != "interrupted":
                last = next((r["value"] for r in reversed(store.points("period-1"))
                             if r.get("restart")), None)
                store.add_stop("period-1", stopped, message, last)
    finally:
        if store is not None:
            store.close()
    events = _events_of(rows)
    points = [printed(r) for r in rows]
    out = {"preset": args.preset, "parameter": args.parameter, "level_m": level,
           "stopped": stopped, "message": message, "points": points, "events": events,
           "resumed": resumed}
    if args.out is not None:
        out["out"] = str(args.out)
    with outputs:
        if args.plot is not None and rows:
            from .. import plots

            fig = plots.arclength_branch(points, events, args.parameter,
                                         f"{args.preset}: periodic orbits in {args.parameter}")
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    lines = [f"{args.preset}: {len(rows)} orbits from {args.parameter} = {args.start:g} towards "
             f"{args.stop:g} on ΔW1 = {level * 1e3:.3f} mm; stopped: {stopped}"
             + (f" ({resumed} read from {args.out})" if resumed else "")]
    lines += [f"  {r['value']:12.6g}  F0 {r['f0_hz']:8.3f} Hz  |λ1| "
              f"{r['multipliers_abs'][0]:.4f}  {'stable' if r['stable'] else 'unstable'}  "
              f"{r['regime']}" + (f"  <- {r['label']}" if r["label"] else "") for r in rows]
    lines += [f"event: {e['type']} at {args.parameter} = {e['value']:.6g}" for e in events]
    emit(out, args.json, "\n".join(lines))
    return _finish(stopped, message, rows, args.out)


def _continue_tube(args) -> int:
    import numpy as np

    from ..continuation.arclength import Event, Point, Restart
    from ..continuation.branch_store import printed
    from ..continuation.coupled_branch import CoupledFamily, CoupledRestart
    from ..experiments.straight_tube import (
        CONTINUATION_PARAMETERS,
        continue_tube_orbits,
        tube_family_maker,
        tube_model,
        tube_set,
    )
    from ..sweeps import read_sweep
    from ..tract.geometry import EXPANSION_INLET_LENGTH, SPEC_TUBE_MOUTH_AREA
    from ..tract.resonances import formants

    tube_set(args.tube_set)
    parameter = args.parameter or "length"
    if parameter not in CONTINUATION_PARAMETERS:
        raise ParameterError(f"unknown parameter {parameter!r}; choose one of "
                             f"{', '.join(CONTINUATION_PARAMETERS)}")
    if args.assign:
        raise ParameterError("--assign is for glottis presets; a tube set fixes its glottis")
    _check_numbers(args)
    shape = {"mouth_area": SPEC_TUBE_MOUTH_AREA if args.mouth_area is None else args.mouth_area,
             "inlet_length": (EXPANSION_INLET_LENGTH if args.inlet_length is None
                              else args.inlet_length)}
    if parameter == "length" and args.length is not None:
        raise ParameterError("--length: the tube length is the continuation parameter here")
    if parameter != "length" and args.length is None:
        raise ParameterError(f"continuing in {parameter} needs the tube length: --length L (m)")
    settings = {"ds": 0.02 if args.ds is None else args.ds,
                "ds_max": 0.05 if args.ds_max is None else args.ds_max,
                "max_steps": args.max_steps, "level": args.level}
    if settings["ds"] > settings["ds_max"]:
        raise ParameterError(f"--ds {settings['ds']:g} exceeds --ds-max {settings['ds_max']:g}")
    make = tube_family_maker(args.tube_set, parameter, args.length, **shape)
    make(args.start)  # the start in the model's domain (a named error otherwise)
    sweeps = [(path, *read_sweep(path)) for path in (args.sweep or [])]  # errors before work
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    outputs.add(args.out, "--out", (".jsonl",))
    _check_out(args, [(path, "--sweep") for path in (args.sweep or [])])
    meta = {"model": "tube", "set": args.tube_set, "parameter": parameter, "from": args.start,
            "direction": 1 if args.stop > args.start else -1, "length": args.length, **shape,
            "level": args.level, "ds": settings["ds"], "ds_max": settings["ds_max"]}
    f1_cache: dict = {}

    def f1_of(length):
        if length not in f1_cache:
            f1_cache[length] = float(formants(tube_model(length, args.tube_set, **shape).geometry,
                                              100, count=1)[0])
        return f1_cache[length]

    rows: list = []
    current = {"name": "period-1"}

    def on_point(pt, fam):
        m = fam.map(pt.x, pt.mu)
        eps = fam.section(pt.mu).params.eps
        length = float(pt.mu) if parameter == "length" else args.length
        periods, lowest = [m.period], m.min_dW1
        if current["name"] != "period-1":  # a point of P∘P: its second period too
            m2 = fam.map(m.s1, pt.mu, False)
            periods, lowest = [m.period, m2.period], min(m.min_dW1, m2.min_dW1)
        closes = bool(lowest <= eps)
        restart = pt.restart
        row = {
            "value": float(pt.mu),
            "length": length,
            "F1": f1_of(length),
            "f0_hz": len(periods) / sum(periods),
            "stable": bool(pt.stable),
            "closes": closes,
            "min_dW1": lowest,
            "multipliers_abs": [float(a) for a in np.abs(pt.multipliers[:6])],
            "regime": ("periodic" if closes else "periodic-no-closure") if len(periods) == 1
            else "period-2",
            "periods_s": periods,
            "branch": current["name"],
            "label": pt.label,
            "converged": pt.converged,
            "x": [float(v) for v in pt.x],
            "restart": None if restart is None else {
                **restart.to_json(), "level": fam.level, "rearm": fam.rearm,
                "relevels": fam.relevels, "steps_before": fam.steps_before},
        }
        rows.append(row)
        if store is not None:
            store.add_point(current["name"], row)

    def family_of(rec) -> CoupledFamily:
        return CoupledFamily(make, rec["level"], rec["rearm"], relevels=rec["relevels"],
                             steps_before=rec["steps_before"])

    def record_stop(name, stopped, message):
        if store is not None and stopped != "interrupted":
            last = next((r["value"] for r in reversed(store.points(name)) if r.get("restart")),
                        None)
            store.add_stop(name, stopped, message, last)

    store = _open_store(args, meta)
    doubled, resumed, fam = [], 0, None
    try:
        plan = None if store is None else store.plan("period-1", args.start, args.stop)
        rows += [] if plan is None else plan.rows
        resumed = len(rows)
        if plan is not None and plan.done:
            stopped, message = plan.stopped, plan.message
            last = next((r for r in reversed(rows) if r.get("restart")), None)
            fam = family_of(last["restart"])
        else:
            restart = None
            if plan is not None and plan.restart is not None:
                rec = plan.restart
                restart = CoupledRestart(Restart.from_json(rec), rec["level"], rec["rearm"],
                                         rec["relevels"], rec["steps_before"])
                store.expect("period-1", plan.pending)
            branch, fam = continue_tube_orbits(
                args.tube_set, args.start, args.stop, parameter=parameter,
                length=args.length, **shape, **settings, on_point=on_point, restart=restart)
            stopped, message = branch.stopped, branch.message
            record_stop("period-1", stopped, message)
        if args.doubled and stopped != "interrupted":
            from ..continuation.coupled_branch import continue_doubled_orbits

            period_doublings = [r for r in rows if r["label"] == "period-doubling"]
            for r in period_doublings:
                name = f"period-2 from {r['value']:.6g}"
                current["name"] = name
                plan2 = None if store is None else store.plan_free(name, args.start, args.stop)
                got = [] if plan2 is None else list(plan2.rows)
                resumed += len(got)
                rows.extend(got)
                if plan2 is not None and plan2.done:
                    doubled.append({"from": r["value"], "stopped": plan2.stopped,
                                    "message": plan2.message})
                    continue
                restart2 = None
                if plan2 is not None and plan2.restart is not None:
                    restart2 = Restart.from_json(plan2.restart)
                    store.expect(name, plan2.pending)
                x = np.asarray(r["x"], float)
                pt = Point(x=x, mu=r["value"], tangent=np.zeros(x.size + 1), multipliers=None,
                           stable=None, s=0.0, label="period-doubling")
                event = Event("period-doubling", r["value"], pt, 0.0, (r["value"], r["value"]))
                try:
                    b2 = continue_doubled_orbits(fam, event, (args.start, args.stop),
                                                 max_steps=args.max_steps, on_point=on_point,
                                                 restart=restart2)
                except CasvoiceError as exc:  # no doubled orbit found there: say so, go on
                    doubled.append({"from": r["value"], "stopped": "error", "message": str(exc)})
                    record_stop(name, "error", str(exc))
                    continue
                doubled.append({"from": r["value"], "stopped": b2.stopped, "message": b2.message})
                record_stop(name, b2.stopped, b2.message)
                if b2.stopped == "interrupted":
                    stopped, message = "interrupted", b2.message
                    break
    finally:
        if store is not None:
            store.close()

    def event_fields(r):
        return {"length": r["length"], "F1": r["F1"], "f0_hz": r["f0_hz"], "branch": r["branch"]}

    events = _events_of(rows, event_fields)
    points = [printed(r) for r in rows]
    out = {"set": args.tube_set, "parameter": parameter, "level_m": fam.level,
           "stopped": stopped, "message": message, "points": points,
           "events": events, **shape, "resumed": resumed}
    if args.doubled:
        out["doubled"] = doubled
    if args.out is not None:
        out["out"] = str(args.out)
    with outputs:
        if args.plot is not None and rows:
            from .. import plots

            title = f"{args.tube_set}: periodic orbits in {parameter}"
            if parameter == "length":
                independent = [r for _, meta_, res in sweeps if meta_.get("mode") != "carry"
                               for r in res]
                carried = {path.stem: res for path, meta_, res in sweeps
                           if meta_.get("mode") == "carry"}
                fig = plots.branch_f0_f1(points, events, independent, carried, title)
            else:
                fig = plots.arclength_branch(points, events, parameter, title)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    lines = [f"{args.tube_set}: {len(rows)} orbits from {parameter} = {args.start:g} towards "
             f"{args.stop:g} on ΔW1 = {fam.level * 1e3:.3f} mm; stopped: {stopped}"
             + (f" ({resumed} read from {args.out})" if resumed else "")]
    lines += [f"  {r['value']:10.5g}  F1 {r['F1']:7.1f} Hz  F0 {r['f0_hz']:8.3f} Hz  |λ1| "
              f"{r['multipliers_abs'][0]:.4f}  {'stable' if r['stable'] else 'unstable'}  "
              f"{r['regime']}" + (f"  <- {r['label']}" if r["label"] else "") for r in rows]
    lines += [f"event: {e['type']} at {parameter} = {e['value']:.6g} (F1 {e['F1']:.1f} Hz)"
              for e in events]
    emit(out, args.json, "\n".join(lines))
    return _finish(stopped, message,
                   [r for r in rows if r["branch"] == "period-1"], args.out)
