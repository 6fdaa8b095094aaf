"""``casvoice continue``: a branch of periodic orbits by pseudo-arclength continuation.

``casvoice continue --preset glottis --parameter p_sub --from 800 --to 250 --out b.jsonl
--plot b.png`` follows the glottis' orbit on the level section ΔW1 = L (which exists whether
or not the glottis closes) through the grazing, with the located events.

``casvoice continue --case set1 --from 0.71 --to 0.20 --out b.jsonl --plot b.png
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
is checked before the file is touched; a symbolic link is refused as ``--out``. The rows
are built by the library (:mod:`casvoice.continuation.records`); this module checks the
arguments and formats them.

``--set PARAM=VALUE`` fixes a parameter of the ``--preset`` (as ``simulate --set``), or with
``--case`` of the case's glottis (as ``sweep --case --set``; not the continuation's own
``--parameter``); the old spellings ``--assign PARAM=VALUE`` and ``--set set1`` (for ``--case
set1``) are accepted in this release, with a note on stderr, and name the same problem in
the branch file (whose header keeps its keys ``assign`` and ``set``; a tube branch's has
``assign`` only when ``--set`` fixes some, so its files written before resume).

JSON contract (``--json``): ``{"preset": str, "parameter": str, "set_params": {name: SI}
(the parameters --set fixes), "level_m": m, "stopped": str,
"message": str, "points": [{"value": float, "f0_hz": Hz, "stable": bool, "closes": bool,
"min_dW1": m, "multipliers_abs": [6 floats], "regime": "periodic"|"periodic-no-closure",
"label": str|null}, ...], "events": [{"type": str, "value": float, "converged": bool}, ...]}``
plus ``"out"``/``"plot"`` paths when written. With ``--case``, ``"case"`` (and ``"set"``,
its old name, for one release) replaces ``"preset"``, each point also has ``length`` (m),
``F1`` (Hz, the tube's first resonance, Dirichlet mouth), ``periods_s`` and ``branch``
("period-1", or "period-2 from L" for the doubled branches of ``--doubled``, whose points
have regime "period-2", F0 = 2/(T1 + T2) and the multipliers of P∘P), each event
``length``, ``F1``, ``f0_hz`` and ``branch``; with ``--doubled``, ``"doubled": [{"from",
"stopped", "message"}, ...]``; ``"resumed"``: the points read from ``--out`` (0 for a new
branch). ``"stopped"`` is one of ``range`` (it reached ``--to``), ``loop`` (it came back to
its first point: closed), ``hopf`` (the oscillation's amplitude went to zero: the orbit
collapses onto the steady state, a Hopf point, estimated in ``"message"``), ``max_steps``,
``ds_min`` (the corrector failed down to the smallest step; ``"message"`` names the last
failure), ``event``, ``callback``, ``interrupted`` or ``error``. Exit status (the table of
``casvoice --help``): 0 when the branch is complete (``range``, ``loop``, ``hopf``); 3 when
it stopped before (e.g. where the parameter leaves the model's domain; --max-steps; a
stored point to resume from that cannot be evaluated): the points found are printed and
kept in ``--out``, and one line on stderr says why; 130 when interrupted, the points kept;
2 for bad arguments or a start with no orbit, nothing found.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from ..errors import ParameterError
from ._common import (
    PLOT_SUFFIXES,
    Outputs,
    add_case_options,
    case_and_assignments,
    check_output_path,
    emit,
    save_figure,
)


def register(sub) -> None:
    p = sub.add_parser(
        "continue",
        help="follow a branch of periodic orbits in a parameter (glottis, or coupled with "
        "--case)",
        description="Pseudo-arclength continuation of periodic orbits on the level section "
        "ΔW1 = L (through grazings), with folds, period doublings, tori and grazings located: "
        "the glottis' (--preset) or, with --case, the straight-tube coupled model's in the "
        "tube length or a glottis parameter.",
    )
    p.add_argument("--preset", default="glottis", help="glottis preset (default glottis)")
    add_case_options(
        p, "a straight-tube case (set1, set2): the coupled model of spec §6",
        "fix another parameter of the --preset, or with --case of the case's glottis "
        "(repeatable, SI units), e.g. --set g=2e-4; the old --set set1|set2 is read as --case "
        "(this release only, with a note)", assign=True)
    p.add_argument("--parameter", default=None,
                   help="the parameter to continue in [p_sub; with --case: length]")
    p.add_argument("--length", type=float, default=None,
                   help="with --case and a glottis --parameter: the tube length (m)")
    p.add_argument("--mouth-area", type=float, default=None,
                   help="with --case: the tube's mouth area (m², default the spec's 3.5e-5)")
    p.add_argument("--inlet-length", type=float, default=None,
                   help="with --case: the length of the tube's inlet at A(0) (m)")
    p.add_argument("--sweep", action="append", type=Path, default=None, metavar="FILE.jsonl",
                   help="with --case: a casvoice sweep file to draw under the branch "
                   "(repeatable: independent and carried)")
    p.add_argument("--from", dest="start", type=float, required=True, help="start value (SI)")
    p.add_argument("--to", dest="stop", type=float, required=True, help="end value (SI)")
    p.add_argument("--level", type=float, default=None,
                   help="section level L in m (default: the mid-range of ΔW1 at the start)")
    p.add_argument("--ds", type=float, default=None,
                   help="first relative arclength step [0.05; with --case 0.02]")
    p.add_argument("--ds-max", type=float, default=None,
                   help="largest relative step [0.2; with --case 0.05]")
    p.add_argument("--max-steps", type=int, default=200, help="most steps [200]")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.jsonl",
                   help="the branch's store: every point appended as it is found; a rerun "
                   "resumes from it")
    p.add_argument("--restart", action="store_true",
                   help="with --out: start the branch file afresh instead of resuming it")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="F0 and |λ| along the branch, stable solid, unstable dashed, events")
    p.add_argument("--doubled", action="store_true",
                   help="with --case: switch onto the period-2 branch at each period doubling "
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


#: The stops at which a branch is complete: its end is --to ("range") or a physical end of
#: the branch, the first point again ("loop") or the orbit collapsing onto the steady
#: state ("hopf"). Every other stop keeps its points and exits 3.
COMPLETE = ("range", "loop", "hopf")


def _finish(branch_stopped: str, message: str, rows: list, out_path) -> int:
    """The exit status of a branch that ended with ``branch_stopped`` (and a line on stderr
    when it did not reach --to)."""
    if branch_stopped in COMPLETE:  # the end of the range, closed, or a Hopf point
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


def _continue(args) -> int:
    from ..continuation.records import continue_level_branch
    from ..parameters import GlottisParameters
    from ..presets import get_preset, is_coupled

    case, assigned = case_and_assignments(args)
    if case is not None:
        return _continue_tube(args, case, assigned)
    for flag in ("length", "mouth_area", "inlet_length", "sweep"):
        if getattr(args, flag) is not None:
            raise ParameterError(f"--{flag.replace('_', '-')} needs --case")
    if args.doubled:
        raise ParameterError("--doubled needs --case")
    args.parameter = args.parameter or "p_sub"
    args.ds = 0.05 if args.ds is None else args.ds
    args.ds_max = 0.2 if args.ds_max is None else args.ds_max
    _check_numbers(args)
    if is_coupled(args.preset):
        raise ParameterError(f"{args.preset!r} couples the glottis to a tract; casvoice continue "
                             "follows the glottis alone: use glottis, glottis-asym, glottis-stiff or leaky")
    if args.parameter not in GlottisParameters.names():
        raise ParameterError(f"unknown parameter {args.parameter!r}; choose one of "
                             f"{', '.join(GlottisParameters.names())}")
    if args.parameter in assigned:
        raise ParameterError(f"--set {args.parameter}=… fixes the parameter the branch is "
                             f"continued in (--parameter {args.parameter}): drop one")
    params = get_preset(args.preset).parameters.with_(**assigned)
    params.with_(**{args.parameter: args.start}).validated()  # the start in the domain
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    outputs.add(args.out, "--out", (".jsonl",))
    _check_out(args)
    # the header's "assign" (the fixed parameters) keeps its name: older files resume
    meta = {"model": "glottis", "preset": args.preset, "parameter": args.parameter,
            "from": args.start, "direction": 1 if args.stop > args.start else -1,
            "assign": {k: assigned[k] for k in sorted(assigned)}, "level": args.level,
            "ds": args.ds, "ds_max": args.ds_max}
    store = _open_store(args, meta)
    try:
        run = continue_level_branch(args.parameter, args.start, args.stop, params,
                                    level=args.level, ds=args.ds, ds_max=args.ds_max,
                                    max_steps=args.max_steps, store=store)
    finally:
        if store is not None:
            store.close()
    rows, events, points = run.rows, run.events(), run.points()
    out = {"preset": args.preset, "parameter": args.parameter,
           "set_params": {k: assigned[k] for k in sorted(assigned)}, "level_m": run.level,
           "stopped": run.stopped, "message": run.message, "points": points, "events": events,
           "resumed": run.resumed}
    if args.out is not None:
        out["out"] = str(args.out)
    with outputs:
        if args.plot is not None and rows:
            from .. import plots

            fig = plots.arclength_branch(points, events, args.parameter,
                                         f"{args.preset}: periodic orbits in {args.parameter}")
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    emit(out, args.json, _text(args.preset, args.parameter, args, run, events))
    return _finish(run.stopped, run.message, rows, args.out)


def _continue_tube(args, case: str, assigned: dict) -> int:
    from ..experiments.straight_tube import (
        CONTINUATION_PARAMETERS,
        continue_tube_branch,
        glottis_overrides,
        tube_family_maker,
        tube_set,
    )
    from ..sweeps import read_sweep
    from ..tract.geometry import EXPANSION_INLET_LENGTH, SPEC_TUBE_MOUTH_AREA

    tube_set(case)
    parameter = args.parameter or "length"
    if parameter not in CONTINUATION_PARAMETERS:
        raise ParameterError(f"unknown parameter {parameter!r}; choose one of "
                             f"{', '.join(CONTINUATION_PARAMETERS)}")
    glottis = glottis_overrides(case, assigned)  # --set: the case's glottis, checked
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
    # the start in the model's domain (a named error otherwise)
    tube_family_maker(case, parameter, args.length, **shape, glottis=glottis)(args.start)
    sweeps = [(path, *read_sweep(path)) for path in (args.sweep or [])]  # errors before work
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    outputs.add(args.out, "--out", (".jsonl",))
    _check_out(args, [(path, "--sweep") for path in (args.sweep or [])])
    # the header's "set" (the tube case) keeps its name: older files resume
    meta = {"model": "tube", "set": case, "parameter": parameter, "from": args.start,
            "direction": 1 if args.stop > args.start else -1, "length": args.length, **shape,
            "level": args.level, "ds": settings["ds"], "ds_max": settings["ds_max"]}
    if glottis:  # the glottis branch's key; only then, so that files written before resume
        meta["assign"] = glottis
    store = _open_store(args, meta)
    try:
        run = continue_tube_branch(case, args.start, args.stop, parameter=parameter,
                                   length=args.length, **shape, glottis=glottis, **settings,
                                   doubled=args.doubled, store=store)
    finally:
        if store is not None:
            store.close()
    rows, events, points = run.rows, run.events(), run.points()
    name = case + "".join(f", {k} = {v:g}" for k, v in glottis.items())
    # "set" is the old option's name: kept beside "case" for this release
    out = {"set": case, "case": case, "parameter": parameter, "set_params": glottis,
           "level_m": run.level, "stopped": run.stopped, "message": run.message,
           "points": points, "events": events, **shape, "resumed": run.resumed}
    if args.doubled:
        out["doubled"] = run.doubled
    if args.out is not None:
        out["out"] = str(args.out)
    with outputs:
        if args.plot is not None and rows:
            from .. import plots

            title = f"{name}: periodic orbits in {parameter}"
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
    emit(out, args.json, _text(name, parameter, args, run, events, tube=True))
    return _finish(run.stopped, run.message, run.branch_rows(), args.out)


def _text(name: str, parameter: str, args, run, events: list, tube: bool = False) -> str:
    """The human-readable branch: a header line naming each column with its unit, a line
    per orbit (with the tube's F1), then the events."""
    from ..parameters import parameter_label

    label = parameter_label(parameter)  # "p_sub (Pa)", "tube length (m)"
    unit = label[label.rindex("(") + 1 : -1] if label.endswith(")") else ""
    lines = [f"{name}: {len(run.rows)} orbits from {parameter} = {args.start:g} towards "
             f"{args.stop:g} on ΔW1 = {run.level * 1e3:.3f} mm; stopped: {run.stopped}"
             + (f" ({run.resumed} read from {args.out})" if run.resumed else "")]
    w = max(len(label), 12)
    lines.append(f"  {label:>{w}}" + ("  F1 (Hz)" if tube else "")
                 + "   F0 (Hz)    |λ1|  stability  regime   (|λ1|: the largest Floquet "
                 "multiplier's modulus, below 1 stable)")
    for r in run.rows:
        lines.append(f"  {r['value']:{w}.6g}" + (f"  {r['F1']:7.1f}" if tube else "")
                     + f"  {r['f0_hz']:8.3f}  {r['multipliers_abs'][0]:.4f}  "
                     f"{'stable' if r['stable'] else 'unstable':9s}  {r['regime']}"
                     + (f"  <- {r['label']}" if r["label"] else ""))
    lines += [f"event: {e['type']} at {parameter} = {e['value']:.6g}" + (f" {unit}" if unit else "")
              + (f" (F1 {e['F1']:.1f} Hz)" if tube else "") for e in events]
    return "\n".join(lines)
