"""``casvoice simulate`` and ``casvoice presets``."""

from __future__ import annotations

import os
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..analysis.metrics import pulse_metrics
from ..coupled import coupled_presets
from ..engines import SCHEMES, simulate
from ..errors import ParameterError
from ..parameters import PRESETS, STATE_NAMES, GlottisParameters, get_preset
from ._common import atomic_path, emit, parse_assignments, save_figure

COUPLED = coupled_presets()
ALL_PRESETS = [*PRESETS, *COUPLED]


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the glottis (alone or with the vocal tract); print F0, OQ, flow, skew",
        description="Simulate a preset: glottis alone (lumped flow constants) or coupled to a "
        "Webster vocal tract (feedforward, feedback).",
    )
    p.add_argument("--preset", default="glottis", help=f"one of: {', '.join(ALL_PRESETS)}")
    p.add_argument(
        "--geometry",
        metavar="NAME|FILE.csv|vtl:SHAPE",
        default=None,
        help="vocal tract of a coupled preset: oe (default), uniform, expansion, a CSV, vtl:SHAPE",
    )
    p.add_argument(
        "--length", type=float, default=None, help="tube length (m) for uniform/expansion"
    )
    p.add_argument("--area", type=float, default=None, help="tube area (m^2) for uniform/expansion")
    p.add_argument(
        "--wav", type=Path, help="coupled presets: write the mouth pressure to FILE.wav (44.1 kHz)"
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="PARAM=VALUE",
        help="override a parameter (SI units); repeatable",
    )
    p.add_argument("--duration", type=float, default=0.5, help="simulated time (s) [0.5]")
    p.add_argument(
        "--scheme", choices=SCHEMES, default="thesis", help="time-stepping engine [thesis]"
    )
    p.add_argument("--dt", type=float, default=2e-5, help="time step (s) [2e-5]")
    p.add_argument(
        "--skip",
        type=float,
        default=None,
        help="transient discarded before metrics (s) [half the run]",
    )
    p.add_argument(
        "--flow-cutoff",
        choices=("eps", "zero"),
        default="eps",
        help="flow stops where dW1 <= eps (spec) or dW1 <= 0 (reference code) [eps]",
    )
    p.add_argument("--no-compile", action="store_true", help="run the interpreted CasADi function")
    p.add_argument("--out", type=Path, help="write the trajectory to FILE.npz")
    p.add_argument("--plot", type=Path, help="write a summary figure to FILE.png")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_simulate)

    q = sub.add_parser("presets", help="list the presets, or show one's parameters")
    q.add_argument("--show", metavar="NAME", help="print every parameter of a preset with its unit")
    q.add_argument("--json", action="store_true")
    q.set_defaults(handler=_presets)


def _simulate(args) -> int:
    if args.out is not None and args.out.suffix != ".npz":
        raise ParameterError(f"--out must name a .npz file, got {args.out}")
    if args.wav is not None and args.wav.suffix.lower() != ".wav":
        raise ParameterError(f"--wav must name a .wav file, got {args.wav}")
    changes = parse_assignments(args.set)
    kw = dict(
        duration=args.duration,
        dt=args.dt,
        scheme=args.scheme,
        flow_cutoff=args.flow_cutoff,
        compile=False if args.no_compile else None,
    )
    if args.preset in COUPLED:
        from ..engines.coupled import simulate_coupled
        from ..tract.geometry import load

        model = COUPLED[args.preset].with_(**changes)
        if args.geometry is not None or args.length is not None or args.area is not None:
            model = model.with_(geometry=load(args.geometry or "oe", args.length, args.area))
        sim = simulate_coupled(model, **kw)
        name = f"{model.name} ({model.geometry.name} tract)"
    else:
        if args.geometry is not None or args.wav is not None:
            raise ParameterError(
                f"--geometry and --wav need a coupled preset ({', '.join(COUPLED)}); "
                f"{args.preset!r} is the glottis alone"
            )
        preset = get_preset(args.preset)
        sim = simulate(preset.parameters.with_(**changes), x0=preset.initial_state, **kw)
        name = preset.name
    if args.skip is not None and not (0 <= args.skip < args.duration):
        raise ParameterError(f"--skip {args.skip} s must lie in [0, duration = {args.duration} s)")
    m = pulse_metrics(sim, skip=args.skip)
    result = {
        "preset": args.preset,
        "scheme": sim.scheme,
        **m.to_dict(),
        "steps": sim.steps,
        "duration_s": sim.duration,
        "dt_s": sim.dt,
        "wall_s": sim.wall_s,
        "compiled": sim.compiled,
        "switches": int(len(sim.switch_times)),
    }
    coupled = args.preset in COUPLED
    if coupled:
        result.update(
            feedback=sim.model.feedback,
            geometry=sim.model.geometry.name,
            mouth_pressure_rms_pa=float(np.sqrt(np.mean(sim.p_mouth[sim.t >= sim.t[-1] / 2] ** 2))),
        )
    if args.out is not None:
        _save_npz(args.out, sim)
        result["out"] = str(args.out)
    if args.wav is not None:
        from ..analysis.spectra import write_wav

        skip = 0.5 * sim.duration if args.skip is None else args.skip
        write_wav(args.wav, sim.t, sim.p_mouth, sim.dt, skip=min(skip, 0.1))
        result["wav"] = str(args.wav)
    if args.plot is not None:
        from ..plots import coupled_summary, glottis_summary

        fig = coupled_summary(sim) if coupled else glottis_summary(sim)
        save_figure(fig, args.plot)
        result["plot"] = str(args.plot)
    text = (
        f"{name} [{sim.scheme}, dt = {sim.dt:g} s, {sim.steps} steps in {sim.wall_s * 1e3:.1f} ms]\n"
        f"  F0             {_fmt(m.f0_hz, '.2f')} Hz over {m.periods} periods\n"
        f"  open quotient  {_fmt(m.open_quotient, '.3f')}\n"
        f"  mean flow      {_fmt(m.mean_flow_lps, '.4f')} L/s (peak {_fmt(m.peak_flow_lps, '.3f')} L/s)\n"
        f"  pulse skew     {_fmt(m.pulse_skew, '.3f')}"
    )
    if m.periods == 0:
        text += "\n  (no self-oscillation in the analysis window: fewer than two glottal openings)"
    emit(result, args.json, text)
    return 0


def _fmt(v, spec):
    return "n/a" if v is None or v != v else format(v, spec)


def _save_npz(path: Path, sim) -> None:
    """Write atomically: nothing half-written is left if anything fails."""
    fd, tmp = atomic_path(path)
    os.close(fd)
    try:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh,
                t=sim.t,
                x=sim.x,
                mode=sim.mode,
                state_names=np.array(STATE_NAMES),
                switch_times=sim.switch_times,
                switch_to_open=sim.switch_to_open,
                parameter_names=np.array(GlottisParameters.names()),
                parameters=sim.params.vector(),
                dt=sim.dt,
                scheme=sim.scheme,
                **(
                    {"p_c": sim.p_c, "p_mouth": sim.p_mouth, "v_mouth": sim.v_mouth}
                    if hasattr(sim, "p_mouth")
                    else {}
                ),
            )
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _presets(args) -> int:
    if args.show is None:
        rows = {name: pr.description for name, pr in PRESETS.items()}
        rows.update({name: _coupled_description(m) for name, m in COUPLED.items()})
        emit({"presets": rows}, args.json, "\n".join(f"{k:15s} {v}" for k, v in rows.items()))
        return 0
    if args.show in COUPLED:
        m = COUPLED[args.show]
        vals = m.parameters.to_dict()
        emit(
            {
                "name": args.show,
                "description": _coupled_description(m),
                "parameters": vals,
                "geometry": m.geometry.summary(),
                "feedback": m.feedback,
                "theta": m.theta,
                "n_elements": m.n_elements,
            },
            args.json,
            f"{args.show}: {_coupled_description(m)}\n"
            + "\n".join(f"  {k:7s} = {v:<12.6g}" for k, v in vals.items()),
        )
        return 0
    pr = get_preset(args.show)
    vals = pr.parameters.to_dict()
    docs = {f.name: f.metadata["doc"] for f in fields(GlottisParameters)}
    docs["H1"] = "derived: supraglottal height A_o/h (m)"
    docs["C_g"] = "derived: glottal loss coefficient 12 mu A_o L2/h (N s)"
    lines = [f"{pr.name}: {pr.description}"] + [
        f"  {k:7s} = {v:<12.6g} {docs[k]}" for k, v in vals.items()
    ]
    lines.append(
        "  initial state: "
        + ", ".join(f"{n}={v:.6g}" for n, v in zip(STATE_NAMES, pr.initial_state))
    )
    emit(
        {
            "name": pr.name,
            "description": pr.description,
            "parameters": vals,
            "initial_state": dict(zip(STATE_NAMES, pr.initial_state.tolist())),
        },
        args.json,
        "\n".join(lines),
    )
    return 0


def _coupled_description(m) -> str:
    return (
        f"Glottis + {m.geometry.name} tract ({m.n_elements} elements, theta = {m.theta}), "
        f"{'feedback' if m.feedback else 'feed-forward (p_c not fed back)'}, b = {m.glottis.b11} N s/m"
    )
