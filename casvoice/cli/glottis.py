"""``casvoice simulate`` and ``casvoice presets``."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..parameters import STATE_NAMES, Conventions, FlowCutoff, GlottisParameters
from ..presets import PRESETS, get_preset, is_coupled
from ._common import PLOT_SUFFIXES, LazyChoices, Outputs, defer_help, emit, parse_assignments


def _schemes():
    from ..engines import SCHEMES

    return SCHEMES


def _tract_bases():
    from ..engines.coupled import TRACT_BASES

    return TRACT_BASES


#: The longest tube --length takes (m): its F1 = c/4L is then below 30 Hz, under any
#: voice's F0, and the tube no longer resonates with the voice.
MAX_TUBE_LENGTH = 3.0
#: The largest tube cross-section --area takes (m^2): Webster's equation models plane
#: waves, and the first cross mode of a circular tube of 2e-3 m^2 (radius 2.5 cm) is at
#: 1.84 c / (2 pi r) = 4 kHz, the top of the spectra analysed.
MAX_TUBE_AREA = 2e-3
#: The most FEM elements N a coupled model takes (the thesis: 100): the compiled chunk and
#: the carried state (2N numbers of the tract, beside the glottis') grow with N.
MAX_ELEMENTS = 1000


def _range(lo, hi, lo_open: bool, hi_open: bool, unit: str) -> str:
    left = "-inf" if lo is None else f"{lo:g}"
    right = "inf" if hi is None else f"{hi:g}"
    return (f"{'(' if lo_open or lo is None else '['}{left}, {right}"
            f"{')' if hi_open or hi is None else ']'} {unit}".rstrip())


def check_number(value, option: str, unit: str, lo=None, hi=None, *, lo_open: bool = False,
                 hi_open: bool = False, why: str = "") -> None:
    """Refuse a numeric option that is NaN/inf or outside ``[lo, hi]`` (``lo_open``,
    ``hi_open``: exclusive bounds; None: unbounded) with a :class:`ParameterError` naming
    the option, its unit and the bounds (``why``: what a bound comes from); ``value`` None
    (not given) passes."""
    if value is None:
        return
    rng = _range(lo, hi, lo_open, hi_open, unit)
    if not math.isfinite(value):
        raise ParameterError(f"{option} {value} must be a finite number in {rng}")
    if (lo is not None and (value <= lo if lo_open else value < lo)) or (
            hi is not None and (value >= hi if hi_open else value > hi)):
        raise ParameterError(f"{option} {value:g} {unit} must lie in {rng}"
                             + (f" ({why})" if why else ""))


def _check_options(args) -> None:
    """Every numeric option of ``simulate`` finite and within its bounds, before any work.
    (The upper bound of --duration is the memory the run needs: the engine's check.)"""
    check_number(args.duration, "--duration", "s", 0.0, None, lo_open=True)
    check_number(args.dt, "--dt", "s", 0.0, args.duration, lo_open=True,
                 why="a step, at most the run's duration")
    steps = int(args.duration / args.dt * (1 + 1e-12))
    if not 1 <= args.every <= steps:
        raise ParameterError(
            f"--every {args.every} must lie in [1, {steps}] steps: keep every K-th step, at "
            f"least one of the {steps} steps of --duration {args.duration:g} s at --dt "
            f"{args.dt:g} s"
        )
    check_number(args.skip, "--skip", "s", 0.0, args.duration, hi_open=True,
                 why="the transient before the metrics, shorter than --duration")
    check_number(args.length, "--length", "m", 0.0, MAX_TUBE_LENGTH, lo_open=True,
                 why="beyond it the tube's F1 is below 30 Hz")
    check_number(args.area, "--area", "m^2", 0.0, MAX_TUBE_AREA, lo_open=True,
                 why="beyond it Webster's plane waves fail below 4 kHz")


#: The fields of a coupled model that ``--set`` may change, beside the glottis parameters.
_MODEL_FIELDS = ("n_elements", "theta", "C_VT", "feedback", "curved")


def _model_changes(changes: dict[str, float]) -> dict:
    """The ``--set`` values meant for a coupled model's own fields, checked and typed: N a
    whole number of elements in [2, MAX_ELEMENTS], theta positive, C_VT at least 0,
    feedback and curved 0 or 1; the other model fields are not numbers."""
    from ..coupled_model import CoupledModel

    out = {}
    for key, v in changes.items():
        if key not in CoupledModel.__dataclass_fields__:
            continue  # a glottis parameter: GlottisParameters.with_ checks it
        if key not in _MODEL_FIELDS:
            raise ParameterError(
                f"--set {key}: not a number of the model; --set changes the glottis "
                f"parameters and {', '.join(_MODEL_FIELDS)} (see --geometry, --conventions)"
            )
        if key == "n_elements":
            check_number(v, "--set n_elements", "elements", 2, MAX_ELEMENTS,
                         why="the compiled chunk grows with N; the thesis uses 100")
            if v != int(v):
                raise ParameterError(f"--set n_elements={v:g}: a whole number of elements")
            out[key] = int(v)
        elif key == "theta":
            check_number(v, "--set theta", "", 0.0, lo_open=True,
                         why="the normalised mouth resistance (1)")
            out[key] = v
        elif key == "C_VT":
            check_number(v, "--set C_VT", "kg/(m^2 s)", 0.0)
            out[key] = v
        else:
            if v not in (0.0, 1.0):
                raise ParameterError(f"--set {key}={v:g}: 1 (on) or 0 (off)")
            out[key] = bool(v)
    return out


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the glottis (alone or with the vocal tract); print F0, OQ, flow, skew",
        description="Simulate a preset: glottis alone (lumped flow constants) or coupled to a "
        "Webster vocal tract (feedforward, feedback). Memory: a run is estimated before it "
        "starts (results, metrics, snapshots) and refused if it needs more than half the "
        "memory available (MemAvailable, or a container's limit) or than "
        "CASVOICE_MEMORY_BUDGET bytes if that is set (inf: no limit); the error names the "
        "--duration and --every that fit. p_sub is bounded at 5000 Pa (physiological); "
        "--set physiological=0 lifts the bound.",
    )
    preset = p.add_argument("--preset", default="glottis", help="a preset name (see presets)")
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
        "--wav",
        type=Path,
        help="coupled presets: write the mouth pressure to FILE.wav (44.1 kHz), the whole run "
        "unless --skip is given",
    )
    p.add_argument(
        "--wav-contact",
        action="store_true",
        help="with --wav: the folds' contact depth max(0, -dW1) as channel 1, a model-made "
        "electroglottograph beside the sound (casvoice iaif FILE.wav reads it as the EGG)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="PARAM=VALUE",
        help="override a parameter (SI units); repeatable",
    )
    p.add_argument("--duration", type=float, default=0.5, help="simulated time (s) [0.5]")
    scheme = p.add_argument("--scheme", default="thesis", help="time-stepping engine [thesis]")
    scheme.choices = LazyChoices(_schemes)
    p.add_argument("--dt", type=float, default=2e-5, help="time step (s) [2e-5]")
    p.add_argument(
        "--every",
        type=int,
        default=1,
        metavar="K",
        help="keep every K-th step in --out/--plot/--wav (long runs: memory); the metrics are "
        "computed on every step all the same [1]",
    )
    p.add_argument(
        "--skip",
        type=float,
        default=None,
        help="transient discarded before metrics (s) [half the run]",
    )
    p.add_argument(
        "--flow-cutoff",
        choices=FlowCutoff.values(),
        default=None,
        help="flow stops where dW1 <= eps (spec) or dW1 <= 0 (reference code) "
        "[eps; zero with --conventions reference]",
    )
    p.add_argument(
        "--conventions",
        choices=Conventions.values(),
        default=None,
        help="coupled presets: the thesis code's conventions at once (its p_c coupling, flow "
        "cutoff at dW1 = 0, C_iner and C_VT by the trapezoid over the FEM nodes) [spec]",
    )
    basis = p.add_argument(
        "--tract-basis",
        default="auto",
        help="coupled presets, the accurate scheme: the TR-BDF2 tract stepped node by node "
        "(nodal) or in its eigenbasis (modal: ~half the cost a step, ~30 ms once); auto: modal "
        "for long runs (simulate's tract_basis) [auto]",
    )
    basis.choices = LazyChoices(_tract_bases)
    p.add_argument("--no-compile", action="store_true", help="run the interpreted CasADi function")
    p.add_argument("--out", type=Path, help="write the trajectory to FILE.npz")
    p.add_argument("--plot", type=Path, help="write a summary figure to FILE.png (.pdf, .svg)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_simulate)

    def fill(_):
        preset.help = f"one of: {', '.join(PRESETS)}"

    defer_help(p, fill)

    q = sub.add_parser("presets", help="list the presets, or show one's parameters")
    q.add_argument("--show", metavar="NAME", help="print every parameter of a preset with its unit")
    q.add_argument("--json", action="store_true")
    q.set_defaults(handler=_presets)


def _simulate(args) -> int:
    from ..analysis.metrics import pulse_metrics

    changes = parse_assignments(args.set)
    _check_options(args)
    model = get_preset(args.preset)  # an unknown name: say so first
    coupled = is_coupled(args.preset)
    tract_options = {"--geometry": args.geometry, "--wav": args.wav,
                     "--conventions": args.conventions}
    given = [k for k, v in tract_options.items() if v is not None]
    if not coupled and given:
        raise ParameterError(
            f"{', '.join(given)} need a coupled preset "
            f"({', '.join(n for n in PRESETS if is_coupled(n))}); {args.preset!r} is the "
            "glottis alone"
        )
    if args.wav_contact and args.wav is None:
        raise ParameterError("--wav-contact adds a channel to --wav: give --wav FILE.wav")
    if args.every > 1 and args.wav is not None:
        raise ParameterError(
            "--wav needs every step (--every 1): keeping every K-th step subsamples the "
            "sound without an anti-alias filter"
        )
    if args.every > 1 and args.plot is not None:
        raise ParameterError(
            "--plot needs every step (--every 1): the figure draws the waveforms and the "
            "pulse metrics from the kept steps"
        )
    outputs = Outputs()
    outputs.add(args.out, "--out", (".npz",))
    outputs.add(args.wav, "--wav", (".wav",))
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    if coupled:
        from ..tract.geometry import load

        model = model.with_(**{**changes, **_model_changes(changes)})
        if args.conventions is not None:
            model = model.with_(conventions=args.conventions)
        if args.geometry is not None or args.length is not None or args.area is not None:
            model = model.with_(geometry=load(args.geometry or "oe", args.length, args.area))
        name = f"{model.name} ({model.geometry.name} tract)"
    else:
        model = model.with_parameters(**changes)
        name = model.name
    from ..engines import simulate
    from ..progress import ProgressBar

    observer = None
    if args.every != 1:
        from ..analysis.metrics import PulseMetricsObserver

        observer = PulseMetricsObserver(model.parameters, args.duration, args.skip)
    sim = simulate(model, args.duration, args.dt, args.scheme, flow_cutoff=args.flow_cutoff,
                   compile=False if args.no_compile else None, every=args.every,
                   observe=observer, progress=ProgressBar(), tract_basis=args.tract_basis)
    m = pulse_metrics(sim, skip=args.skip) if observer is None else observer.result()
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
        "every": sim.every,
    }
    if coupled:
        result.update(
            feedback=sim.model.feedback,
            geometry=sim.model.geometry.name,
            mouth_pressure_rms_pa=_rms_after(sim.t, sim.p_mouth, args.skip),
            tract_basis=sim.tract_basis,
        )
    with outputs:
        if args.out is not None:
            from ..results_io import save_npz

            outputs.write(args.out, lambda tmp: save_npz(sim, tmp))
            result["out"] = str(args.out)
        if args.wav is not None:
            from ..analysis.spectra import write_wav

            skip = 0.0 if args.skip is None else args.skip  # the whole run, onset included
            sound = [sim.p_mouth, sim.contact_depth] if args.wav_contact else sim.p_mouth
            outputs.write(args.wav, lambda tmp: write_wav(tmp, sim.t, sound, sim.dt, skip=skip))
            result["wav"] = str(args.wav)
        if args.plot is not None:
            from ..plots import coupled_summary, glottis_summary
            from ._common import save_figure

            fig = coupled_summary(sim) if coupled else glottis_summary(sim)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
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


def _presets(args) -> int:
    if args.show is None:
        rows = {name: PRESETS[name].description for name in PRESETS}
        emit({"presets": rows}, args.json, "\n".join(f"{k:15s} {v}" for k, v in rows.items()))
        return 0
    pr = get_preset(args.show)
    vals = pr.parameters.to_dict()
    if is_coupled(args.show):
        emit(
            {
                "name": args.show,
                "description": pr.description,
                "parameters": vals,
                "geometry": pr.geometry.summary(),
                "feedback": pr.feedback,
                "theta": pr.theta,
                "n_elements": pr.n_elements,
                "conventions": pr.conventions,
            },
            args.json,
            f"{args.show}: {pr.description}\n"
            + "\n".join(f"  {k:7s} = {v:<12.6g}" for k, v in vals.items()),
        )
        return 0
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


def _rms_after(t, p, skip: float | None) -> float:
    """The RMS (Pa) of ``p`` (Pa) at the times ``t`` (s) from ``skip`` on (s; None: the
    run's second half, as the metrics' default transient)."""
    start = t[-1] / 2 if skip is None else skip
    kept = p[t >= start]
    return float(np.sqrt(np.mean(kept**2))) if kept.size else float("nan")
