"""``casvoice sweep``: the straight-tube F0–F1 experiment (spec §6, thesis Figs. 4.5–4.7).

``casvoice sweep --set set1 --out set1.jsonl --plot f0f1.png --spectrum-plot spec.png``
runs one simulation per tube length on a process pool. Each finished point is appended to
``--out`` at once: an interrupted sweep keeps what it finished, and the same command again
runs only what is missing (``--retry-failed`` also reruns failed points).

JSON contract (``--json``): ``{"set": str, "store": path|null, "computed": int,
"failed": [{"length": m, "type": str, "message": str}, ...], "points": [{"length": m,
"F1": Hz, "F1_resistive": Hz, "B1_resistive": Hz, "f0_hz": Hz, "open_quotient": 1,
"mean_flow_lps": L/s, "peak_flow_lps": L/s, "pulse_skew": 1, "periods": int,
"period_spread": 1, "f0_source": "openings"|"signal", "closes": bool, "min_dW1": m,
"regime": str, "regime_k": int, "f0_feedforward_hz": Hz, "mouth_area": m^2,
"inlet_length": m}, ...], "lock_in": {"F1_low": Hz, "F1_high": Hz, "points": int,
"f0_low": Hz, "f0_high": Hz}|null}`` (points sorted by length; the spectra stay in the store; the
pulse metrics are null where the glottis does not close) plus ``"plot"`` /
``"spectrum_plot"`` paths when written.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ParameterError
from ._common import (
    PLOT_SUFFIXES,
    LazyChoices,
    Outputs,
    check_output_path,
    defer_help,
    emit,
    save_figure,
)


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
        help="straight-tube F0-F1 sweep (spec §6), on a process pool, resumable",
        description="F0 against the tube resonance F1: one coupled simulation per tube "
        "length, feedback on.",
    )

    def describe_sets(parser):
        sets = "; ".join(f"{k}: {v.description}" for k, v in _tube_sets().items())
        parser.description += f" Sets: {sets}."

    defer_help(p, describe_sets)
    tube_set = p.add_argument(
        "--set", dest="set_name", default="set1", help="glottis and length range (default set1)"
    )
    tube_set.choices = LazyChoices(lambda: sorted(_tube_sets()))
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
        "A_m = 3.5e-5, as spec §6 prescribes)",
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
        help="worker processes (default: the CPU count; 1: this process)",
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
            if count < 1:
                raise ValueError
            return np.round(np.linspace(start, stop, count), 6)
        return np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ParameterError(
            f"--lengths expects START:STOP:COUNT (COUNT >= 1) or a comma "
            f"list of lengths in m, got {text!r}"
        ) from None


def _sweep(args) -> int:
    from ..experiments.straight_tube import straight_tube_sweep

    if args.out is not None:  # append-only: every finished point is kept, not renamed at the end
        check_output_path(args.out, "--out", (".jsonl",))
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    outputs.add(args.spectrum_plot, "--spectrum-plot", PLOT_SUFFIXES)
    if args.elements < 2:
        raise ParameterError(f"--elements must be >= 2, got {args.elements}")
    tube = {k: v for k, v in (("mouth_area", args.mouth_area),
                                ("inlet_length", args.inlet_length)) if v is not None}
    lengths = _parse_lengths(args.lengths)
    settings = dict(duration=args.duration, dt=args.dt, scheme=args.scheme,
                    n_elements=args.elements, feedback=not args.no_feedback,
                    retry_failed=args.retry_failed, **tube)
    mode = "carry" if args.mode == "hysteresis" else args.mode
    if args.mode == "hysteresis" and lengths is None:
        from ..experiments.straight_tube import lengths_for

        lengths = lengths_for(args.set_name)
    res = straight_tube_sweep(args.set_name, lengths, args.out if mode == "independent" else
                              _chain_store(args.out, "forward", args.mode), mode=mode,
                              workers=args.workers, **settings)
    chains = {}
    if args.mode == "hysteresis":
        chains["forward"] = res
        chains["backward"] = straight_tube_sweep(
            args.set_name, lengths[::-1], _chain_store(args.out, "backward", args.mode),
            mode="carry", **settings)
        res = straight_tube_sweep(args.set_name, lengths, args.out, workers=args.workers,
                                  **settings)
    elif mode == "carry":
        chains["carried"] = res
    ok = sorted((p.result for p in res.points if p.ok), key=lambda r: r["length"])
    out = {
        "set": args.set_name,
        "mode": args.mode,
        "store": None if args.out is None else str(args.out),
        "computed": res.computed + sum(c.computed for c in chains.values() if c is not res),
        "failed": [{"length": p.point["length"], **p.error} for p in res.failed],
        "points": [_public(r) for r in ok],
    }
    for name, c in chains.items():
        if c is not res:
            out[name] = [_public(p.result) for p in c.points if p.ok]
    title = f"straight tube, {args.set_name}" + (" (feed-forward)" if args.no_feedback else "")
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
    lines.append(f"  {'length (m)':>10s} {'F1 (Hz)':>8s} {'F0 (Hz)':>8s} {'F0 ff':>8s} "
                 f"{'OQ':>6s} {'skew':>6s}  regime")
    lines += [
        f"  {r['length']:10.3f} {r['F1']:8.1f} {_fmt(r['f0_hz'], '8.2f')} "
        f"{_fmt(r.get('f0_feedforward_hz'), '8.2f')} {_fmt(r['open_quotient'], '6.3f')} "
        f"{_fmt(r['pulse_skew'], '6.3f')}  {r.get('regime', '')}"
        + ("" if r.get("closes", True) else " (no closure: F0 from the signal)")
        for r in ok
    ]
    lines += [f"  {f['length']:10.3f} failed: {f['type']}: {f['message']}" for f in out["failed"]]
    from ..experiments.straight_tube import LOCK_RTOL, lock_in_range

    lock = lock_in_range(ok)
    out["lock_in"] = lock
    if lock is not None:
        lines.append(f"  F0 locked onto F1 (within {LOCK_RTOL:.0%}) from F1 = {lock['F1_low']:.1f} "
                     f"to {lock['F1_high']:.1f} Hz ({lock['points']} tubes)")
    lines += [f"wrote {out[k]}" for k in ("plot", "spectrum_plot") if k in out]
    emit(out, args.json, "\n".join(lines))
    return 0


def _public(r: dict) -> dict:
    """A point for the JSON output: the spectrum and the end state stay in the store."""
    return {k: v for k, v in r.items() if k not in ("spectrum_db", "end_state", "sim_wall_s")}


def _chain_store(out, direction: str, mode: str):
    """Where a carried chain is kept: ``--out`` itself for ``--mode carry``, beside it for the
    two chains of ``--mode hysteresis``."""
    if out is None or mode == "carry":
        return out
    return out.with_name(f"{out.stem}.{direction}{out.suffix}")


def _fmt(v, spec: str) -> str:
    """A number, or n/a for a missing one (None: e.g. no closure, so no open quotient)."""
    width = int(spec.split(".")[0] or 0)
    return f"{'n/a':>{width}s}" if v is None or v != v else format(v, spec)
