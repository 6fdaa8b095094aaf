"""``casvoice sweep``: the straight-tube F0–F1 experiment (spec §6, thesis Figs. 4.5–4.7).

``casvoice sweep --case set1 --out set1.jsonl --plot f0f1.png --spectrum-plot spec.png``
runs one simulation per tube length on a process pool. Each finished point is appended to
``--out`` at once: an interrupted sweep keeps what it finished, and the same command again
runs only what is missing (``--retry-failed`` also reruns failed points). ``--case`` names
the case (set1, set2); ``--set PARAM=VALUE`` (repeatable) fixes a parameter of the case's
glottis, as ``simulate --set`` does the preset's (``--case set2 --set p_sub=900``); the old
spelling ``--set set1`` of the case is accepted in this release, with a note on stderr.

JSON contract (``--json``): ``{"set": str, "case": str, "set_params": {name: SI}, "store":
path|null, "computed": int,
"failed": [{"length": m, "type": str, "message": str}, ...], "points": [{"length": m,
"F1": Hz, "F1_resistive": Hz, "B1_resistive": Hz, "f0_hz": Hz, "open_quotient": 1,
"mean_flow_lps": L/s, "peak_flow_lps": L/s, "pulse_skew": 1, "periods": int,
"period_spread": 1, "f0_source": "openings"|"signal", "closes": bool, "min_dW1": m,
"regime": str, "regime_k": int, "f0_feedforward_hz": Hz, "regime_feedforward": str,
"regime_feedforward_k": int, "mouth_area": m^2,
"inlet_length": m}, ...], "lock_in": {"F1_low": Hz, "F1_high": Hz, "points": int,
"f0_low": Hz, "f0_high": Hz}|null, "notes": [str, ...]}`` (points sorted by length; the
spectra stay in the store; the pulse metrics are null where the glottis does not close) plus
``"plot"`` / ``"spectrum_plot"`` paths when written, and with ``--mode hysteresis`` the
chains' points and failures (``"forward"``, ``"forward_failed"``, ``"backward"``, ...).

Every option and point is checked when the arguments are read (exit status 2, nothing
written): finite, within its bounds, each tube buildable, the scheme's step condition at the
shortest tube, and the memory of the points that run at once. Points that fail as they run
are recorded (in the store too) and the others computed; then the exit status is 3 and
stderr names the failed lengths.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import ParameterError
from ..progress import ProgressBar
from ._common import (
    PLOT_SUFFIXES,
    LazyChoices,
    Outputs,
    add_case_options,
    case_and_assignments,
    check_output_path,
    defer_help,
    emit,
    save_figure,
)
from .glottis import MAX_ELEMENTS, MAX_TUBE_AREA, MAX_TUBE_LENGTH, check_number

#: The most points --lengths takes.
MAX_POINTS = 10_000
#: The most worker processes --workers takes (each also needs its memory: checked).
MAX_WORKERS = 512
#: Memory a worker process takes before its point (bytes): Python, NumPy, SciPy, CasADi and
#: the compiled chunk, 134 MB resident measured on x86_64 Linux, rounded up.
WORKER_BYTES = 200e6


def _tube_sets() -> dict:
    from ..experiments.straight_tube import TUBE_SETS

    return TUBE_SETS


def _schemes():
    from ..engines import SCHEMES

    return SCHEMES


def register(sub) -> None:
    # the tube sets live with the experiment (scipy.signal, the tract): listed on demand only
    p = sub.add_parser(
        "sweep",
        help="the thesis' straight-tube F0-F1 experiment (its Figs. 4.5-4.7: F0 against the "
        "tube's first resonance F1), on a process pool, resumable",
        description="F0 against the tube resonance F1: one coupled simulation per tube "
        "length, feedback on.",
    )

    def describe_sets(parser):
        sets = "; ".join(f"{k}: {v.description}" for k, v in _tube_sets().items())
        parser.description += f" Sets: {sets}."

    defer_help(p, describe_sets)
    add_case_options(
        p,
        "the straight-tube case: its glottis and length range (default set1)",
        "fix a parameter of the case's glottis (repeatable, SI units), e.g. --set p_sub=900; "
        "the old --set set1|set2 is read as --case (this release only, with a note)",
    )
    p.add_argument(
        "--lengths",
        metavar="START:STOP:COUNT",
        default=None,
        help="tube lengths in m (default: the set's range, 1 cm apart)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=0.6,
        help="simulated time per point in s; the first half is discarded (0.6)",
    )
    p.add_argument("--dt", type=float, default=2e-5, help="time step in s (2e-5)")
    scheme = p.add_argument(
        "--scheme",
        default="accurate",
        help="engine (default accurate: these tubes close the glottis faster than the thesis "
        "scheme's step condition allows at 2e-5 s)",
    )
    scheme.choices = LazyChoices(_schemes)
    p.add_argument(
        "--mode",
        choices=("independent", "carry", "hysteresis"),
        default="independent",
        help="independent: every tube from the default state (a process pool); carry: the "
        "lengths in the order given (0.30:0.16:15 goes towards shorter tubes), each from the "
        "previous tube's whole end state; hysteresis: both carried directions and the "
        "independent runs, plotted together, in OUT and OUT.forward.jsonl / "
        "OUT.backward.jsonl [independent]",
    )
    p.add_argument("--elements", type=int, default=100, help="FEM elements N (100)")
    p.add_argument(
        "--mouth-area",
        type=float,
        default=None,
        metavar="M2",
        help="the tube's area after the expansion in m^2 (default: the oe tract's mouth area "
        "A_m = 3.5e-5: the tube loads the glottis as that tract does)",
    )
    p.add_argument(
        "--inlet-length",
        type=float,
        default=None,
        metavar="M",
        help="length of the narrow inlet in m (default 0.006)",
    )
    p.add_argument(
        "--no-feedback",
        action="store_true",
        help="feed-forward: the tube cannot act on the folds (a control run)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes computing points, this one included (default: the CPU count; 1: "
        "only this one)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.jsonl",
        help="keep every finished point here; rerunning resumes from it",
    )
    p.add_argument("--retry-failed", action="store_true", help="rerun failed points")
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="F0 against F1 with F0 = F1, 2F0 = F1, 3F0 = F1 (Figs. 4.5, 4.7)",
    )
    p.add_argument(
        "--spectrum-plot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="mouth-pressure spectrum against F1 (Fig. 4.6)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_sweep)


def _parse_lengths(text: str | None):
    import numpy as np

    if text is None:
        return None
    parts = text.split(":")
    try:
        if len(parts) == 3:
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        else:
            values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ParameterError(
            f"--lengths expects START:STOP:COUNT (COUNT >= 1) or a comma "
            f"list of lengths in m, got {text!r}"
        ) from None
    if len(parts) != 3:
        if len(values) > MAX_POINTS:
            raise ParameterError(f"--lengths gives {len(values)} lengths: at most {MAX_POINTS}")
        return np.array(values)
    if not 1 <= count <= MAX_POINTS:
        raise ParameterError(f"--lengths {text}: COUNT {count} must lie in [1, {MAX_POINTS}] "
                             "points")
    for name, v in (("START", start), ("STOP", stop)):
        check_number(v, f"--lengths {text}: {name}", "m", 0.0, MAX_TUBE_LENGTH, lo_open=True)
    return np.round(np.linspace(start, stop, count), 6)


def _check_options(args, lengths) -> None:
    """Every numeric option finite and within its bounds, with its unit, and every point a
    tube that can be built, before anything is run or written. ``lengths`` (m): the
    points, parsed."""
    from ..experiments.straight_tube import lengths_for, tube_set
    from ..tract.geometry import EXPANSION_INLET_LENGTH, EXPANSION_TRANSITION_LENGTH

    tube_set(args.set_name)  # an unknown set: named with the known ones
    check_number(args.duration, "--duration", "s", 0.0, None, lo_open=True)
    check_number(args.dt, "--dt", "s", 0.0, args.duration, lo_open=True,
                 why="a step, at most the run's duration")
    if not 2 <= args.elements <= MAX_ELEMENTS:
        raise ParameterError(f"--elements {args.elements} must lie in [2, {MAX_ELEMENTS}] FEM "
                             "elements (the thesis uses 100; the compiled chunk grows with N)")
    check_number(args.mouth_area, "--mouth-area", "m^2", 0.0, MAX_TUBE_AREA, lo_open=True,
                 why="beyond it Webster's plane waves fail below 4 kHz")
    inlet = EXPANSION_INLET_LENGTH if args.inlet_length is None else args.inlet_length
    # the tube is the inlet, a transition, then the mouth section: it must be longer
    shortest = inlet + EXPANSION_TRANSITION_LENGTH
    tubes = lengths_for(args.set_name) if lengths is None else lengths
    if args.inlet_length is not None:
        check_number(args.inlet_length, "--inlet-length", "m", 0.0,
                     float(min(tubes)) - EXPANSION_TRANSITION_LENGTH, lo_open=True,
                     hi_open=True, why=f"the inlet and the {EXPANSION_TRANSITION_LENGTH:g} m "
                     f"transition must fit in the shortest tube, {float(min(tubes)):g} m")
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise ParameterError(f"--workers {args.workers} must lie in [1, {MAX_WORKERS}] "
                             "processes")
    if lengths is None:
        return
    for v in lengths:
        check_number(float(v), "--lengths: the length", "m", shortest, MAX_TUBE_LENGTH,
                     lo_open=True, why=f"longer than the inlet ({inlet:g} m) and the "
                     f"transition ({EXPANSION_TRANSITION_LENGTH:g} m); at most "
                     f"{MAX_TUBE_LENGTH:g} m, beyond which F1 is below 30 Hz")
    seen = set()
    for v in lengths:
        if float(v) in seen:
            raise ParameterError(f"--lengths gives {float(v):g} m twice: every tube once")
        seen.add(float(v))


def _check_runs(args, lengths) -> tuple[int | None, list[str]]:
    """What every point's runs need, checked before the sweep starts: the scheme's step
    condition at the shortest tube (its F1 is the highest), and the memory of the points
    that run at once (the coupled run, its feed-forward twin and a worker process each)
    against the budget. Returns ``(workers, notes)``: without --workers, as many workers as
    the memory allows up to the CPU count (a note says so when that is fewer)."""
    from ..engines.coupled import Y as COUPLED_Y
    from ..engines.coupled import state_layout
    from ..engines.driver import estimate_memory, format_bytes, memory_budget
    from ..engines.run import N_OUTER, STEPS_INNER
    from ..engines.scheme import STEP_OUTPUTS, get_scheme
    from ..experiments.straight_tube import lengths_for, tube_model

    if lengths is None:
        lengths = lengths_for(args.set_name)
    tube = {k: v for k, v in (("mouth_area", args.mouth_area),
                                ("inlet_length", args.inlet_length)) if v is not None}
    sch = get_scheme(args.scheme)
    model = tube_model(float(min(lengths)), args.set_name, n_elements=args.elements,
                       glottis=args.glottis, **tube)
    sch.check_step_size(args.dt, model.parameters, tract_f1_hz=model.tract_f1_hz())
    layout = dict(steps_inner=STEPS_INNER, n_outer=N_OUTER)

    def point(duration):  # a point's two runs: coupled, then its feed-forward twin
        return (estimate_memory(duration, args.dt, 1, COUPLED_Y.size,
                                state_size=state_layout(sch, args.elements + 1).size,
                                snapshot_copies=3.0, **layout).total
                + estimate_memory(duration, args.dt, 1, STEP_OUTPUTS.size,
                                  state_size=sch.z.size, **layout).total)

    if args.mode == "independent":
        workers = min((os.cpu_count() or 1) if args.workers is None else args.workers,
                      len(lengths))
    else:
        workers = 1  # the carried chains run in this process, one point at a time

    def need(duration):
        return workers * (point(duration) + WORKER_BYTES) if workers > 1 else point(duration)

    budget, where = memory_budget()
    if budget is None or need(args.duration) <= budget:
        return args.workers, []
    fit = int(budget // (point(args.duration) + WORKER_BYTES))
    if args.workers is None and args.mode == "independent" and fit >= 1:
        return fit, [f"{fit} worker(s), not {workers} (one a CPU): that many points of "
                     f"{format_bytes(point(args.duration))} fit in the "
                     f"{format_bytes(budget)} allowed ({where})"]
    fixes = []
    if need(args.dt) <= budget:  # the longest duration that fits, by bisection
        d, bad = args.dt, args.duration
        for _ in range(60):
            mid = (d * bad) ** 0.5
            d, bad = (mid, bad) if need(mid) <= budget else (d, mid)
        fixes.append(f"--duration {d:.3g} or less")
    if workers > 1 and fit >= 1:
        fixes.append(f"--workers {fit}")
    raise ParameterError(
        f"sweep: {workers} point(s) at once of --duration {args.duration:g} s at --dt "
        f"{args.dt:g} s need {format_bytes(need(args.duration))} "
        f"({format_bytes(point(args.duration))} a point"
        + (f", {format_bytes(WORKER_BYTES)} a worker process" if workers > 1 else "")
        + f"), more than the {format_bytes(budget)} allowed ({where}); use "
        + (" or ".join(fixes) if fixes else "a larger budget")
    )


def _sweep(args) -> int:
    from ..experiments.straight_tube import glottis_overrides, straight_tube_sweep

    case, assigned = case_and_assignments(args)
    args.set_name = "set1" if case is None else case
    args.glottis = glottis_overrides(args.set_name, assigned)  # --set: checked before any file
    if args.out is not None:  # append-only: every finished point is kept, not renamed at the end
        check_output_path(args.out, "--out", (".jsonl",))
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    outputs.add(args.spectrum_plot, "--spectrum-plot", PLOT_SUFFIXES)
    lengths = _parse_lengths(args.lengths)
    _check_options(args, lengths)
    workers, notes = _check_runs(args, lengths)
    tube = {k: v for k, v in (("mouth_area", args.mouth_area),
                                ("inlet_length", args.inlet_length)) if v is not None}
    settings = dict(duration=args.duration, dt=args.dt, scheme=args.scheme,
                    n_elements=args.elements, feedback=not args.no_feedback,
                    glottis=args.glottis, retry_failed=args.retry_failed,
                    progress=ProgressBar(), **tube)
    mode = "carry" if args.mode == "hysteresis" else args.mode
    if args.mode == "hysteresis" and lengths is None:
        from ..experiments.straight_tube import lengths_for

        lengths = lengths_for(args.set_name)
    res = straight_tube_sweep(args.set_name, lengths, args.out if mode == "independent" else
                              _chain_store(args.out, "forward", args.mode), mode=mode,
                              workers=workers, **settings)
    chains = {}
    if args.mode == "hysteresis":
        chains["forward"] = res
        chains["backward"] = straight_tube_sweep(
            args.set_name, lengths[::-1], _chain_store(args.out, "backward", args.mode),
            mode="carry", **settings)
        res = straight_tube_sweep(args.set_name, lengths, args.out, workers=workers,
                                  **settings)
    elif mode == "carry":
        chains["carried"] = res
    ok = [p.result for p in res.points if p.ok]
    if mode != "carry":  # a carried chain keeps its order: the way it was carried matters
        ok.sort(key=lambda r: r["length"])
    # every failed point, of the chains too: (where, length, error)
    failures = [(name, p) for name, c in chains.items() if c is not res for p in c.failed]
    failures += [(None, p) for p in res.failed]
    if failures:
        where = f"; they are kept in {args.out}" if args.out else ""
        listed = ", ".join(f"{p.point['length']:g} m" + (f" ({name})" if name else "")
                           for name, p in failures)
        notes.append(f"{len(failures)} point(s) failed: {listed}{where}; --retry-failed "
                     "reruns them")
    out = {
        "set": args.set_name,  # the old option's name: kept beside "case" for this release
        "case": args.set_name,
        "set_params": args.glottis,
        "mode": args.mode,
        "store": None if args.out is None else str(args.out),
        "computed": res.computed + sum(c.computed for c in chains.values() if c is not res),
        "failed": [{"length": p.point["length"], **p.error} for p in res.failed],
        "points": [_public(r) for r in ok],
    }
    for name, c in chains.items():
        if c is not res:
            out[name] = [_public(p.result) for p in c.points if p.ok]
            out[f"{name}_failed"] = [{"length": p.point["length"], **p.error}
                                     for p in c.failed]
    title = (f"straight tube, {args.set_name}"
             + "".join(f", {k} = {v:g}" for k, v in args.glottis.items())
             + (" (feed-forward)" if args.no_feedback else ""))
    with outputs:
        if ok and args.plot is not None:
            from .. import plots

            carried = {name: [p.result for p in c.points if p.ok] for name, c in chains.items()}
            fig = plots.f0_vs_f1(ok if args.mode != "carry" else [], title, carried=carried)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
        if ok and args.spectrum_plot is not None:
            from .. import plots

            spec = plots.spectrum_vs_f1(ok, title=title)
            outputs.write(args.spectrum_plot, lambda tmp: save_figure(spec, tmp))
            out["spectrum_plot"] = str(args.spectrum_plot)
    lines = [
        f"{title}: {len(res.points)} lengths, {res.computed} computed now, "
        f"{len(res.failed)} failed" + (f", kept in {args.out}" if args.out else "")
    ]
    if mode == "carry" and ok:
        lines.append(f"  carried from {ok[0]['length']:g} to {ok[-1]['length']:g} m, each tube "
                     "from the previous one's end state, in this order:")
    # --mode hysteresis: the two carried chains' F0 beside the independent runs'
    by_chain = {name: {p.result["length"]: p.result for p in c.points if p.ok}
                for name, c in chains.items() if c is not res}
    lines.append(f"  {'length (m)':>10s} {'F1 (Hz)':>8s} {'F0 (Hz)':>8s} {'F0 ff':>8s} "
                 f"{'OQ':>6s} {'skew':>6s}"
                 + "".join(f" {CHAIN_COLUMNS[name]:>8s}" for name in by_chain) + "  regime")
    lines += [
        f"  {r['length']:10.3f} {r['F1']:8.1f} {_fmt(r['f0_hz'], '8.2f')} "
        f"{_fmt(r.get('f0_feedforward_hz'), '8.2f')} {_fmt(r['open_quotient'], '6.3f')} "
        f"{_fmt(r['pulse_skew'], '6.3f')}"
        + "".join(f" {_fmt(c.get(r['length'], {}).get('f0_hz'), '8.2f')}"
                  for c in by_chain.values())
        + f"  {_regime(r.get('regime'), r.get('regime_k'))}"
        + ("" if r.get("closes", True) else " (no closure: F0 from the signal)")
        + ("" if r.get("regime_feedforward") in (None, "periodic", "periodic-no-closure")
           else f"; ff {_regime(r['regime_feedforward'], r.get('regime_feedforward_k'))}")
        for r in ok
    ]
    if by_chain:
        lines.append("  F0 fwd: carried from the first length to the last; F0 bwd: the other "
                     "way; F0: every tube from the default state (where they differ, the "
                     "oscillations coexist)")
    lines += [f"  {f['length']:10.3f} failed: {f['type']}: {f['message']}" for f in out["failed"]]
    from ..experiments.straight_tube import LOCK_RTOL, lock_in_range

    lock = lock_in_range(ok)
    out["lock_in"] = lock
    if lock is not None:
        lines.append(f"  F0 locked onto F1 (within {LOCK_RTOL:.0%}) from F1 = {lock['F1_low']:.1f} "
                     f"to {lock['F1_high']:.1f} Hz ({lock['points']} tubes)")
    lines += [f"wrote {out[k]}" for k in ("plot", "spectrum_plot") if k in out]
    out["notes"] = notes
    lines += [f"note: {n}" for n in notes]
    emit(out, args.json, "\n".join(lines))
    if failures:  # a result to look at: exit status 3, and what to look at on stderr
        print(f"casvoice sweep: {notes[-1]}", file=sys.stderr)
        return 3
    return 0


#: The text table's column of each carried chain of ``--mode hysteresis``.
CHAIN_COLUMNS = {"forward": "F0 fwd", "backward": "F0 bwd"}


def _public(r: dict) -> dict:
    """A point for the JSON output: the spectrum and the end state stay in the store."""
    return {k: v for k, v in r.items() if k not in ("spectrum_db", "end_state", "sim_wall_s")}


def _chain_store(out, direction: str, mode: str):
    """Where a carried chain is kept: ``--out`` itself for ``--mode carry``, beside it for the
    two chains of ``--mode hysteresis``."""
    if out is None or mode == "carry":
        return out
    return out.with_name(f"{out.stem}.{direction}{out.suffix}")


def _regime(name: str | None, k: int | None) -> str:
    """A regime as the table prints it: period-k with its k (period-2), others as named."""
    if name == "period-k" and k:
        return f"period-{k}"
    return name or ""


def _fmt(v, spec: str) -> str:
    """A number, or n/a for a missing one (None: e.g. no closure, so no open quotient)."""
    width = int(spec.split(".")[0] or 0)
    return f"{'n/a':>{width}s}" if v is None or v != v else format(v, spec)
