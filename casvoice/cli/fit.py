"""``casvoice fit FILE.wav``: the glottis fitted to a recording (issue 10 §3).

JSON contract (``--json``): ``{"file": str, "channel": int|"mean", "start_s": s, "end_s": s,
"fs_hz": Hz, "preset": str, "free": {name: SI}, "start": {name: SI}, "bounds": {name: [lo,
hi]}, "parameters": {field: SI} (the GlottisParameters fields changed, for ``casvoice
simulate --preset P --scheme accurate --set field=value ...``), "simulate_args": str,
"target": {"f0_hz", "oq", "cycles", "period_cv", "start_s", "end_s"} (from the file's
start), "model": {"f0_hz", "oq" (the detector's), "oq_event" (the glottis' own open
quotient: the share of the period with ΔW1 > ε, 1 without closure)}, "residual":
{"shape_rms", "shape_rms_start" (fractions of the pulse's span), "f0_rel", "oq",
"spectrum_rms_db"}, "spectrum": {"target_db", "model_db", "start_db" (harmonics 2 … K re
H1), "rms_db", "rms_db_start", "fitted", "fitted_max_hz"} | null,
"identifiability": {"singular_values", "directions", "std_log", "prior_std_log",
"interval_95": {name: [lo, hi]}, "determined": {name: bool}, "noise_scale"},
"weights": {...}, "check": {"f0_hz", "oq", "f0_error_rel", "oq_error", "passed"} | null,
"polarity_flipped": bool, "method": "qcp"|"iaif" (the tract estimate), "notes": [str],
"success": bool, "iterations": int,
"evaluations": int, "seconds": s}`` plus ``"plot"`` with ``--plot``.

Exit status 2, nothing written, for an unreadable file, no voiced frames, too few regular
cycles, a bad option; 3 when the fit ran but the check failed (F0 off by more than 1 % or
OQ by more than 0.05): the answer is printed, and says so.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ParameterError
from ._common import PLOT_SUFFIXES, Outputs, audio_fields, emit, parse_assignments, save_figure

GLOTTIS_PRESETS = ("glottis", "glottis-asym", "glottis-stiff")


def register(sub) -> None:
    p = sub.add_parser(
        "fit",
        help="fit the glottis (its periodic orbit's pulse shape, F0 and OQ) to the inverse-"
        "filtered flow of a recording FILE.wav, with IPOPT and exact gradients",
    )
    p.add_argument("file", type=Path, metavar="FILE.wav", help="the recording")
    p.add_argument("--preset", default="glottis", choices=GLOTTIS_PRESETS,
                   help="the glottis to start from (default glottis)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a start parameter (SI units), repeatable")
    p.add_argument("--free", default="k_scale,g,C_iner",
                   help="comma list from p_sub, k_scale, f1,f2 (together), g, b, C_iner, "
                   "C_g (default k_scale,g,C_iner)")
    p.add_argument("--p-sub", type=float, default=None, metavar="PA",
                   help="a calibration: the subglottal pressure (Pa) to hold")
    p.add_argument("--mean-flow", type=float, default=None, metavar="L/S",
                   help="a calibration: the mean glottal flow in L/s, fitted (free p_sub "
                   "for it to act)")
    p.add_argument("--cycles", type=int, default=8, help="cycles averaged into the target (8)")
    p.add_argument("--spectrum", type=float, default=None, metavar="DB",
                   help="also fit the spectrum envelope (harmonic levels re H1) with this "
                   "rms tolerance in dB, e.g. 1")
    p.add_argument("--spectrum-max-hz", type=float, default=1000.0, metavar="HZ",
                   help="highest harmonic the envelope term uses (1000: above, inverse "
                   "filtering tilts the envelope by several dB)")
    p.add_argument("--prior-factor", type=float, default=3.0,
                   help="prior width of each free quantity: a factor at one standard "
                   "deviation around the start (3)")
    p.add_argument("--dt", type=float, default=2e-5, help="the model's step in s (2e-5)")
    p.add_argument("--no-check", action="store_true",
                   help="skip the simulation of the fitted parameters")
    r = p.add_argument_group("recording")
    r.add_argument("--channel", type=int, default=None, metavar="K",
                   help="channel, 0-based (default the mean)")
    r.add_argument("--start", type=float, default=None, metavar="S", help="start in s")
    r.add_argument("--end", type=float, default=None, metavar="E", help="end in s")
    r.add_argument("--fs", type=float, default=10000.0, help="analysis rate in Hz (10000)")
    r.add_argument("--order", type=int, default=None, metavar="N",
                   help="tract LPC order (2 fs/2000 + 4)")
    r.add_argument("--method", choices=("qcp", "iaif"), default="qcp",
                   help="the tract estimate: quasi-closed-phase analysis (default) or IAIF")
    r.add_argument("--lip", type=float, default=None,
                   help="lip-radiation coefficient in (0, 1]; 1 (default) integrates exactly")
    r.add_argument("--fmin", type=float, default=60.0, help="lowest F0 searched, Hz (60)")
    r.add_argument("--fmax", type=float, default=500.0, help="highest F0 searched, Hz (500)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="measured and fitted pulses, and the intervals of the free quantities")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_fit)


def _options(args):
    from ..inverse.fit_parameters import check_free
    from ..inverse.glottis_fit import FitWeights

    free = check_free(s.strip() for s in args.free.split(",") if s.strip())
    if args.p_sub is not None and "p_sub" in free:
        raise ParameterError("--p-sub holds p_sub at a calibrated value; do not also free it")
    if args.mean_flow is not None and not args.mean_flow > 0:
        raise ParameterError(f"--mean-flow must be positive (L/s), got {args.mean_flow:g}")
    if not 1 <= args.cycles <= 100:
        raise ParameterError(f"--cycles must lie in 1 … 100, got {args.cycles}")
    if not args.fs >= 4000:
        raise ParameterError(f"--fs must be at least 4000 Hz, got {args.fs:g}")
    if args.lip is not None and not 0 < args.lip <= 1:
        raise ParameterError(f"--lip must lie in (0, 1], got {args.lip:g}")
    if not 0 < args.dt <= 1e-4:
        raise ParameterError(f"--dt must lie in (0, 1e-4] s, got {args.dt:g}")
    if args.spectrum is not None and not args.spectrum > 0:
        raise ParameterError(f"--spectrum must be a positive tolerance in dB, got "
                             f"{args.spectrum:g}")
    if not args.spectrum_max_hz > 0:
        raise ParameterError(f"--spectrum-max-hz must be positive, got {args.spectrum_max_hz:g}")
    weights = FitWeights(prior_factor=args.prior_factor, spectrum=args.spectrum,
                         spectrum_max_hz=args.spectrum_max_hz)
    iaif = {"vt_order": args.order, "lip": 1.0 if args.lip is None else args.lip,
            "method": args.method, "fmin": args.fmin, "fmax": args.fmax}
    return free, weights, iaif


def _fit(args) -> int:
    from ..parameters import GLOTTIS_PRESETS as PRE

    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    free, weights, iaif = _options(args)
    changes = parse_assignments(args.set)
    if args.p_sub is not None:
        changes["p_sub"] = args.p_sub
    params = PRE[args.preset].parameters.with_(**changes)

    from ..analysis.audio import read_audio
    from ..inverse.recording_fit import fit_recording

    audio = read_audio(args.file, channel=args.channel, start=args.start, end=args.end,
                       rate=args.fs)
    rf = fit_recording(audio, params, free, cycles=args.cycles, weights=weights, dt=args.dt,
                       mean_flow=None if args.mean_flow is None else args.mean_flow * 1e-3,
                       check=not args.no_check, iaif_options=iaif)
    fit, tg = rf.fit, rf.target
    target = tg.to_dict()
    target["start_s"] += audio.start
    target["end_s"] += audio.start
    set_args = " ".join(f"--set {k}={v:.6g}" for k, v in fit.parameters.items())
    out = {
        **audio_fields(args.file, audio),
        "preset": args.preset,
        "free": fit.free,
        "start": fit.start,
        "bounds": fit.bounds,
        "parameters": fit.parameters,
        "simulate_args": f"--preset {args.preset} --scheme accurate {set_args}".strip(),
        "target": target,
        "model": {"f0_hz": fit.f0_hz, "oq": fit.oq, "oq_event": fit.oq_event},
        "residual": {
            "shape_rms": fit.shape_rms,
            "shape_rms_start": fit.shape_rms_start,
            "f0_rel": fit.f0_hz / tg.f0_hz - 1,
            "oq": None if (tg.oq is None or fit.oq is None) else fit.oq - tg.oq,
            "spectrum_rms_db": None if fit.spectrum is None else fit.spectrum["rms_db"],
        },
        "spectrum": fit.spectrum,
        "identifiability": fit.identifiability.to_dict(),
        "weights": vars(fit.weights),
        "check": rf.check,
        "polarity_flipped": rf.flipped,
        "method": rf.iaif.method,
        "notes": rf.notes,
        "success": fit.success,
        "iterations": fit.iterations,
        "evaluations": fit.evaluations,
        "seconds": fit.seconds,
    }
    with outputs:
        if args.plot is not None:
            from ..inverse.fit_plots import plot_recording_fit

            fig = plot_recording_fit(rf)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp))
            out["plot"] = str(args.plot)
    emit(out, args.json, _text(out, fit))
    return 0 if (rf.check is None or rf.check["passed"]) else 3


def _text(out, fit) -> str:
    tg, m = out["target"], out["model"]
    idf = fit.identifiability
    lines = [
        f"fit of {out['file']} ({out['start_s']:.3f}–{out['end_s']:.3f} s): {tg['cycles']} "
        f"cycles at {tg['start_s']:.3f}–{tg['end_s']:.3f} s, from preset {out['preset']}",
        f"  measured: F0 = {tg['f0_hz']:.2f} Hz, OQ = "
        + ("–" if tg["oq"] is None else f"{tg['oq']:.3f}"),
        f"  model:    F0 = {m['f0_hz']:.2f} Hz, OQ = "
        + ("–" if m["oq"] is None else f"{m['oq']:.3f}")
        + f"; shape rms {out['residual']['shape_rms']:.3f} of the span "
        f"(start {out['residual']['shape_rms_start']:.3f})",
    ]
    sp = out["spectrum"]
    if sp is not None:
        lines.append(f"  spectrum envelope (harmonics 2–{len(sp['target_db']) + 1} re H1): rms "
                     f"{sp['rms_db']:.2f} dB (start {sp['rms_db_start']:.2f} dB), "
                     + ("fitted" if sp["fitted"] else "not fitted (--spectrum DB fits it)"))
    lines += [
        "  free (start → fitted, 95 % interval, by the data or the prior):",
    ]
    for k, v in fit.free.items():
        lo, hi = idf.interval[k]
        lines.append(f"    {k:8s} {fit.start[k]:11.4g} → {v:11.4g}   [{lo:.4g}, {hi:.4g}]  "
                     + ("data" if idf.determined[k] else "prior"))
    sv = ", ".join(f"{s:.3g}" for s in idf.singular_values)
    lines.append(f"  singular values (relative): {sv}")
    weakest = idf.directions[-1]
    lines.append("  least determined direction: "
                 + ", ".join(f"{k} {v:+.2f}" for k, v in weakest.items()))
    chk = out["check"]
    if chk is not None:
        if chk["f0_hz"] is None:
            lines.append("  check: the fitted parameters' simulation has no whole cycle: FAILED")
        else:
            oq = "–" if chk["oq"] is None else f"{chk['oq']:.3f}"
            lines.append(
                f"  check by simulation: F0 = {chk['f0_hz']:.2f} Hz "
                f"({100 * chk['f0_error_rel']:+.2f} %), OQ = {oq}: "
                + ("passed" if chk["passed"] else "FAILED (F0 within 1 %, OQ within 0.05)")
            )
    lines.append(f"  simulate with: casvoice simulate {out['simulate_args']}")
    lines += [f"  note: {n}" for n in out["notes"]]
    lines.append(f"  {out['iterations']} IPOPT iterations, {out['evaluations']} orbit "
                 f"evaluations, {out['seconds']:.1f} s"
                 + ("" if out["success"] else " (IPOPT did not report success)"))
    if "plot" in out:
        lines.append(f"wrote {out['plot']}")
    return "\n".join(lines)
