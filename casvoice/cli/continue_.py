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

Every point is appended to ``--out`` (JSON Lines) as soon as it is found: a continuation
that stops or is interrupted keeps what it found.

JSON contract (``--json``): ``{"preset": str, "parameter": str, "level_m": m, "stopped": str,
"message": str, "points": [{"value": float, "f0_hz": Hz, "stable": bool, "closes": bool,
"min_dW1": m, "multipliers_abs": [6 floats], "regime": "periodic"|"periodic-no-closure",
"label": str|null}, ...], "events": [{"type": str, "value": float, "converged": bool}, ...]}``
plus ``"out"``/``"plot"`` paths when written. With ``--set``, ``"set"`` replaces ``"preset"``,
each point also has ``length`` (m), ``F1`` (Hz, the tube's first resonance, Dirichlet
mouth), ``periods_s`` and ``branch`` ("period-1", or "period-2 from L" for the doubled
branches of ``--doubled``, whose points have regime "period-2", F0 = 2/(T1 + T2) and the
multipliers of P∘P), each event ``length``, ``F1``, ``f0_hz`` and ``branch``; with
``--doubled``, ``"doubled": [{"from", "stopped", "message"}, ...]``. A continuation that cannot go on (the
corrector fails down to the smallest step, e.g. where the parameter leaves the model's
domain) prints what it found, keeps it in ``--out``, and exits with status 2 naming why.
"""

from __future__ import annotations

import json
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
                   help="append every point here as it is found")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="F0 and |λ| along the branch, stable solid, unstable dashed, events")
    p.add_argument("--doubled", action="store_true",
                   help="with --set: switch onto the period-2 branch at each period doubling "
                   "found and continue it too")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_continue)


def _continue(args) -> int:
    import numpy as np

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
    if is_coupled(args.preset):
        raise ParameterError(f"{args.preset!r} couples the glottis to a tract; casvoice continue "
                             "follows the glottis alone: use glottis, glottis-asym or glottis-stiff")
    if args.parameter not in GlottisParameters.names():
        raise ParameterError(f"unknown parameter {args.parameter!r}; choose one of "
                             f"{', '.join(GlottisParameters.names())}")
    if args.start == args.stop:
        raise ParameterError("--from and --to must differ")
    if args.out is not None:  # appended as the points come: checked now, not renamed later
        check_output_path(args.out, "--out", (".jsonl",))
        args.out.write_text("")
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    params = get_preset(args.preset).parameters.with_(**parse_assignments(args.assign))
    eps = params.eps
    rows = []
    level_box = {}

    def on_point(pt):
        p = params.with_(**{args.parameter: float(pt.mu)})
        m = level_map(pt.x, p, level_box["level"])
        row = {
            "value": float(pt.mu),
            "f0_hz": 1.0 / m.period,
            "stable": bool(pt.stable),
            "closes": bool(m.min_dW1 <= eps),
            "min_dW1": m.min_dW1,
            "multipliers_abs": [float(a) for a in np.abs(pt.multipliers[:6])],
            "regime": "periodic" if m.min_dW1 <= eps else "periodic-no-closure",
            "label": pt.label,
        }
        rows.append(row)
        if args.out is not None:
            with open(args.out, "a", encoding="utf-8") as f:
                f.write(json.dumps(row) + "\n")

    # the level is fixed by the first orbit; continue_level_orbits reports it back
    from ..continuation import level_section as LS
    from ..engines.run import simulate_glottis

    if args.level is None:
        sim = simulate_glottis(params.with_(**{args.parameter: args.start}), duration=0.3,
                               scheme="accurate", progress=False)
        level_box["level"] = LS._level_for(sim, 0.15)
    else:
        level_box["level"] = args.level
    branch, level = continue_level_orbits(
        args.parameter, args.start, args.stop, params, level=level_box["level"], ds=args.ds,
        ds_max=args.ds_max, max_steps=args.max_steps, on_point=on_point)
    events = [{"type": e.kind, "value": float(e.mu), "converged": bool(e.converged)}
              for e in branch.events]
    out = {"preset": args.preset, "parameter": args.parameter, "level_m": level,
           "stopped": branch.stopped, "message": branch.message, "points": rows,
           "events": events}
    if args.out is not None:
        out["out"] = str(args.out)
    with outputs:
        if args.plot is not None and rows:
            from .. import plots

            fig = plots.arclength_branch(rows, events, args.parameter,
                                     f"{args.preset}: periodic orbits in {args.parameter}")
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    lines = [f"{args.preset}: {len(rows)} orbits from {args.parameter} = {args.start:g} towards "
             f"{args.stop:g} on ΔW1 = {level * 1e3:.3f} mm; stopped: {branch.stopped}"]
    lines += [f"  {r['value']:12.6g}  F0 {r['f0_hz']:8.3f} Hz  |λ1| "
              f"{r['multipliers_abs'][0]:.4f}  {'stable' if r['stable'] else 'unstable'}  "
              f"{r['regime']}" + (f"  <- {r['label']}" if r["label"] else "") for r in rows]
    lines += [f"event: {e['type']} at {args.parameter} = {e['value']:.6g}" for e in events]
    emit(out, args.json, "\n".join(lines))
    if branch.stopped in ("ds_min", "error"):
        # the points found are printed and kept in --out; the stop itself is an error
        raise CasvoiceError(
            f"the continuation stopped at {args.parameter} = {rows[-1]['value']:.6g} "
            f"({branch.stopped}): {branch.message}; the {len(rows)} points found are kept"
            + (f" in {args.out}" if args.out is not None else "")
        )
    return 0


def _continue_tube(args) -> int:
    import numpy as np

    from ..experiments.straight_tube import (
        CONTINUATION_PARAMETERS,
        continue_tube_orbits,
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
    if args.start == args.stop:
        raise ParameterError("--from and --to must differ")
    shape = {"mouth_area": SPEC_TUBE_MOUTH_AREA if args.mouth_area is None else args.mouth_area,
             "inlet_length": (EXPANSION_INLET_LENGTH if args.inlet_length is None
                              else args.inlet_length)}
    if parameter == "length" and args.length is not None:
        raise ParameterError("--length: the tube length is the continuation parameter here")
    if parameter != "length" and args.length is None:
        raise ParameterError(f"continuing in {parameter} needs the tube length: --length L (m)")
    sweeps = [(path, *read_sweep(path)) for path in (args.sweep or [])]  # errors before work
    if args.out is not None:
        check_output_path(args.out, "--out", (".jsonl",))
        args.out.write_text("")
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    f1_cache: dict = {}

    def f1_of(length):
        if length not in f1_cache:
            f1_cache[length] = float(formants(tube_model(length, args.tube_set, **shape).geometry,
                                              100, count=1)[0])
        return f1_cache[length]

    rows = []
    branch_name = {"name": "period-1"}

    def on_point(pt, fam):
        m = fam.map(pt.x, pt.mu)
        eps = fam.section(pt.mu).params.eps
        length = float(pt.mu) if parameter == "length" else args.length
        periods, lowest = [m.period], m.min_dW1
        if branch_name["name"] != "period-1":  # a point of P∘P: its second period too
            m2 = fam.map(m.s1, pt.mu, False)
            periods, lowest = [m.period, m2.period], min(m.min_dW1, m2.min_dW1)
        closes = bool(lowest <= eps)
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
            "branch": branch_name["name"],
            "label": pt.label,
        }
        rows.append(row)
        if args.out is not None:
            with open(args.out, "a", encoding="utf-8") as f:
                f.write(json.dumps(row) + "\n")

    settings = {"ds": 0.02 if args.ds is None else args.ds,
                "ds_max": 0.05 if args.ds_max is None else args.ds_max,
                "max_steps": args.max_steps, "level": args.level, "on_point": on_point}
    if parameter != "length":
        settings["length"] = args.length
    branch, fam = continue_tube_orbits(args.tube_set, args.start, args.stop, parameter=parameter,
                                       **shape, **settings)
    events = []

    def add_events(br, name):
        by_value = {r["value"]: r for r in rows if r["branch"] == name}
        for e in br.events:
            r = by_value.get(float(e.mu))
            length = float(e.mu) if parameter == "length" else args.length
            events.append({"type": e.kind, "value": float(e.mu), "length": length,
                           "F1": f1_of(length), "f0_hz": None if r is None else r["f0_hz"],
                           "branch": name, "converged": bool(e.converged)})

    add_events(branch, "period-1")
    doubled = []
    if args.doubled:
        from ..continuation.coupled_branch import continue_doubled_orbits

        for e in branch.events_of("period-doubling"):
            branch_name["name"] = f"period-2 from {e.mu:.6g}"
            try:
                b2 = continue_doubled_orbits(fam, e, (args.start, args.stop),
                                             max_steps=args.max_steps, on_point=on_point)
            except CasvoiceError as exc:  # no doubled orbit found there: say so, go on
                doubled.append({"from": float(e.mu), "stopped": "error", "message": str(exc)})
                continue
            add_events(b2, branch_name["name"])
            doubled.append({"from": float(e.mu), "stopped": b2.stopped, "message": b2.message})
    out = {"set": args.tube_set, "parameter": parameter, "level_m": fam.level,
           "stopped": branch.stopped, "message": branch.message, "points": rows,
           "events": events, **shape}
    if args.doubled:
        out["doubled"] = doubled
    if args.out is not None:
        out["out"] = str(args.out)
    with outputs:
        if args.plot is not None and rows:
            from .. import plots

            title = f"{args.tube_set}: periodic orbits in {parameter}"
            if parameter == "length":
                independent = [r for _, meta, res in sweeps if meta.get("mode") != "carry"
                               for r in res]
                carried = {path.stem: res for path, meta, res in sweeps
                           if meta.get("mode") == "carry"}
                fig = plots.branch_f0_f1(rows, events, independent, carried, title)
            else:
                fig = plots.arclength_branch(rows, events, parameter, title)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    lines = [f"{args.tube_set}: {len(rows)} orbits from {parameter} = {args.start:g} towards "
             f"{args.stop:g} on ΔW1 = {fam.level * 1e3:.3f} mm; stopped: {branch.stopped}"]
    lines += [f"  {r['value']:10.5g}  F1 {r['F1']:7.1f} Hz  F0 {r['f0_hz']:8.3f} Hz  |λ1| "
              f"{r['multipliers_abs'][0]:.4f}  {'stable' if r['stable'] else 'unstable'}  "
              f"{r['regime']}" + (f"  <- {r['label']}" if r["label"] else "") for r in rows]
    lines += [f"event: {e['type']} at {parameter} = {e['value']:.6g} (F1 {e['F1']:.1f} Hz)"
              for e in events]
    emit(out, args.json, "\n".join(lines))
    if branch.stopped in ("ds_min", "error"):
        raise CasvoiceError(
            f"the continuation stopped at {parameter} = "
            f"{rows[-1]['value'] if rows else args.start:.6g} ({branch.stopped}): "
            f"{branch.message}; the {len(rows)} points found are kept"
            + (f" in {args.out}" if args.out is not None else "")
        )
    return 0
