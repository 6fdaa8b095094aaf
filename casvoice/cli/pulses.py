"""``casvoice iaif`` (inverse filtering of a coupled run) and ``casvoice pulsefit`` (the flow
constants fitted to an LF pulse), spec §7.

JSON contracts (``--json``):

* ``iaif`` → ``{"preset": str, "geometry": str, "source": "mouth"|"radiated", "fs_hz": Hz,
  "formants_hz": [...], "bandwidths_hz": [...], "webster_hz": [...] (resistive mouth),
  "flow_correlation": float, "flow_delay_s": s, "flow_correlation_at_zero_delay": float}``
  plus ``"plot"`` with ``--plot``.
* ``pulsefit`` → ``{"free": [...], "parameters": {name: SI}, "start": {name: SI},
  "rms_rel": float, "rms_rel_start": float, "singular_values": [...], "unique": bool,
  "null_direction": {name: float}, "amplitude_m": m, "open_time_s": s, "lf": {"tp", "te",
  "ta", "tc"} (s), "success": bool}`` plus ``"plot"`` with ``--plot``.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ParameterError
from ._common import PLOT_SUFFIXES, Outputs, emit, save_figure


def register(sub) -> None:
    p = sub.add_parser(
        "iaif",
        help="IAIF of a coupled run: formants and glottal flow from "
        "the mouth signal, against the model (Table 4.1, Fig. 4.2)",
    )
    p.add_argument(
        "--preset",
        default="feedforward",
        choices=("feedforward", "feedback"),
        help="coupled preset (default feedforward)",
    )
    p.add_argument(
        "--geometry",
        default="oe",
        metavar="NAME|FILE.csv|vtl:SHAPE",
        help="vocal tract (default oe)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=0.6,
        help="simulated time in s; the second half is analysed (0.6)",
    )
    p.add_argument(
        "--source",
        choices=("mouth", "radiated"),
        default="mouth",
        help="mouth pressure (no lip radiation to undo; default) or the derivative "
        "of the mouth flow (lip radiation 0.97 undone)",
    )
    p.add_argument("--fs", type=float, default=10000.0, help="analysis rate in Hz (10000)")
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="recovered against model flow (Fig. 4.2)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_iaif)

    q = sub.add_parser(
        "pulsefit",
        help="fit the flow constants of (2.12) to an LF pulse "
        "(Fig. 5.1), with their identifiability",
    )
    q.add_argument(
        "--free",
        default="C_iner,C_g,C_VT",
        help="comma list from C_iner, C_g, C_VT, p_sub (default C_iner,C_g,C_VT)",
    )
    q.add_argument(
        "--lf",
        default="0.7,0.9,0.02",
        metavar="TP,TE,TA",
        help="LF timing as fractions of the open time: tp, te, ta (0.7,0.9,0.02)",
    )
    q.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="target, fitted and starting pulses (Fig. 5.1)",
    )
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.set_defaults(handler=_pulsefit)


def _iaif(args) -> int:
    from ..analysis.iaif import flow_agreement, simulation_iaif
    from ..engines.coupled import simulate_coupled
    from ..presets import get_preset
    from ..tract.geometry import load
    from ..tract.resonances import resistive

    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    if not args.duration > 0.1:
        raise ParameterError(f"--duration must exceed 0.1 s for the analysis, got {args.duration}")
    model = get_preset(args.preset).with_(geometry=load(args.geometry))
    sim = simulate_coupled(model, duration=args.duration)
    res, _, ug = simulation_iaif(sim, args.fs, args.source)
    agree = flow_agreement(res.flow, ug, res.fs)
    web = resistive(sim.system, count=4).frequencies_hz
    out = {
        "preset": args.preset,
        "geometry": model.geometry.name,
        "source": args.source,
        "fs_hz": args.fs,
        "formants_hz": res.formants_hz.tolist(),
        "bandwidths_hz": res.bandwidths_hz.tolist(),
        "webster_hz": web.tolist(),
        "flow_correlation": agree["correlation"],
        "flow_delay_s": agree["lag_s"],
        "flow_correlation_at_zero_delay": agree["correlation_at_zero_lag"],
    }
    if args.plot is not None:
        from .. import plots

        with outputs:
            fig = plots.iaif_flow(sim, args.fs, args.source)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
        out["plot"] = str(args.plot)
    lines = [f"IAIF of {args.preset} / {model.geometry.name} ({args.source}, {args.fs:g} Hz):"]
    lines += [
        f"  F{k} = {f:7.1f} Hz   Webster (resistive mouth) {w:7.1f} Hz   ({100 * (f / w - 1):+.1f} %)"
        for k, (f, w) in enumerate(zip(res.formants_hz[:4], web), 1)
    ]
    lines.append(
        f"  flow correlation {agree['correlation']:.3f} at a delay of "
        f"{1e3 * agree['lag_s']:.1f} ms ({agree['correlation_at_zero_lag']:.3f} at none)"
    )
    if "plot" in out:
        lines.append(f"wrote {out['plot']}")
    emit(out, args.json, "\n".join(lines))
    return 0


def _pulsefit(args) -> int:
    from ..inverse.pulsefit import fit_pulse, reference_lf_target

    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    free = tuple(s.strip() for s in args.free.split(",") if s.strip())
    try:
        rp, re, ra = (float(v) for v in args.lf.split(","))
    except ValueError:
        raise ParameterError(f"--lf expects three fractions TP,TE,TA, got {args.lf!r}") from None
    # the opening and open time of the reference glottis drive the flow equation
    target, A, T, lf = reference_lf_target(rp, re, ra)
    fit = fit_pulse(target, A, T, free=free)
    out = {
        "free": list(free),
        "parameters": fit.parameters,
        "start": fit.start,
        "rms_rel": fit.rms_rel,
        "rms_rel_start": fit.rms_rel_start,
        "singular_values": fit.singular_values.tolist(),
        "unique": fit.unique,
        "null_direction": fit.null_direction,
        "amplitude_m": A,
        "open_time_s": T,
        "lf": {"tp": lf.tp, "te": lf.te, "ta": lf.ta, "tc": lf.tc},
        "success": fit.success,
    }
    if args.plot is not None:
        from .. import plots

        with outputs:
            fig = plots.pulse_fit(fit)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
        out["plot"] = str(args.plot)
    lines = [
        f"LF target (tp, te, ta = {rp:g}, {re:g}, {ra:g} of T = {T * 1e3:.2f} ms), opening "
        f"A = {A * 1e3:.3f} mm:"
    ]
    lines += [f"  {k} = {v:.5g}   (start {fit.start[k]:.5g})" for k, v in fit.parameters.items()]
    lines.append(
        f"  rms misfit {100 * fit.rms_rel:.2f} % of the peak (start {100 * fit.rms_rel_start:.2f} %)"
    )
    lines.append(
        "  relative singular values "
        + ", ".join(f"{v:.2e}" for v in fit.singular_values)
        + (
            ""
            if fit.unique
            else "  -> NOT UNIQUE along "
            + ", ".join(f"{k} {v:+.3f}" for k, v in fit.null_direction.items())
        )
    )
    if "plot" in out:
        lines.append(f"wrote {out['plot']}")
    emit(out, args.json, "\n".join(lines))
    return 0
