"""``casvoice iaif`` (inverse filtering of a coupled run) and ``casvoice pulsefit`` (the flow
constants fitted to an LF pulse), spec §7.

JSON contracts (``--json``):

* ``iaif`` → ``{"preset": str, "geometry": str, "source": "mouth"|"radiated", "fs_hz": Hz,
  "formants_hz": [...], "bandwidths_hz": [...], "webster_hz": [...] (resistive mouth),
  "flow_correlation": float, "flow_delay_s": s, "flow_correlation_at_zero_delay": float}``
  plus ``"plot"`` with ``--plot``.
* ``iaif FILE.wav`` → ``{"file": str, "channel": int|"mean", "start_s": s, "end_s": s,
  "fs_hz": Hz, "f0_hz": Hz (median over voiced frames), "formants_hz": [...],
  "bandwidths_hz": [...] (medians over voiced frames), "voiced_frames": int,
  "clipped_share": float, "polarity_flipped": bool, "method": "iaif"|"qcp", "notes": [str],
  "frames": [{"t_s", "voiced", "f0_hz" (null if unvoiced)}], "gci_s": [s], "goi_s": [s] (glottal closure and
  opening instants of the recovered flow, from the file's start; every GCI found, the GOIs of
  the whole pulses), "voice_quality": {name: median}, "voice_quality_iqr": {name: IQR} (OQ,
  ClQ, SQ, NAQ, QOQ per cycle; H1H2_db, hrf_childers_db, hrf_amplitude_db per voiced frame;
  null where none; see ``casvoice.analysis.voice_quality``), "egg": null | {"gci_s": [s],
  "goi_s": [s] (EGG time, from the file's start, not delay-corrected), "oq": {"median",
  "q1", "q3", "per_cycle"} (DECOM: GOI to the next GCI over the period), "cq":
  {"criterion", "median", "q1", "q3"}, "polarity": "positive"|"inverted", "f0_hz", "cycles",
  "source": {"channel": K} | {"file": str}, "detected": str|null (the features that found
  the EGG channel), "delay_s": s (acoustic GCI minus EGG GCI), "acoustic_vs_egg":
  {"gci_error_ms", "goi_error_ms", "oq_error": {"median", "q1", "q3", "median_abs"},
  "matched_cycles", "egg_cycles", "matched_share", "delay_s"}, "notes": [str]}}`` plus
  ``"out"``, ``"flow_wav"``, ``"plot"``, ``"csv"`` when written. A channel that looks like an
  EGG (:func:`casvoice.analysis.egg.looks_like_egg`) of a 2-channel file given without
  ``--channel`` is read as the EGG, never averaged into the sound. Frame times are rounded
  to the sample period (:func:`sample_round`); GCI and GOI keep their sub-sample estimates.
* ``iaif FILE.wav FILE.wav ...`` (many) → ``{"files": [one such object per file, in order],
  "csv": str (with --csv)}``; a progress bar on stderr (on a terminal); ``--out``,
  ``--flow-wav``, ``--plot`` name folders (NAME.npz, NAME.flow.wav, NAME.png for the input
  NAME.wav); ``--egg`` (one recording's EGG) is refused.
* ``--csv TABLE.csv``: one row per file and frame (40 ms frames every 10 ms), columns
  ``file, frame`` (0-based, the order of ``"frames"``), ``t_s`` (the frame's centre, s in the
  file), ``voiced`` (1/0), ``f0_hz``, ``F1_hz`` … ``F4_hz``, the quotients ``OQ, ClQ, SQ, NAQ,
  QOQ`` (median over the whole pulses whose closure lies in the frame) and ``H1H2_db,
  hrf_childers_db, hrf_amplitude_db`` of the frame's flow; empty where there is none (an
  unvoiced frame has only its time).
* ``pulsefit`` → ``{"free": [...], "parameters": {name: SI}, "start": {name: SI},
  "rms_rel": float, "rms_rel_start": float, "singular_values": [...], "unique": bool,
  "null_direction": {name: float}, "amplitude_m": m, "open_time_s": s, "lf": {"tp", "te",
  "ta", "tc"} (s), "success": bool}`` plus ``"plot"`` with ``--plot``.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import ParameterError
from ._common import PLOT_SUFFIXES, Outputs, audio_fields, emit, save_figure
from ._recording import (
    DEFAULT_LIP,
    DEFAULT_METHOD,
    NAMES,
    add_egg_options,
    add_recording_options,
    check_fs,
    egg_of,
    read_recording,
    recording_options,
    resolve_channels,
)

#: Options that only apply to a recording (``casvoice iaif FILE.wav``).
_FILE_ONLY = tuple(n for n in NAMES if n != "fs") + ("out", "flow_wav", "csv", "egg_channel",
                                                     "egg")
#: Per-cycle and per-voiced-frame voice-quality columns of ``--csv``
#: (:data:`casvoice.analysis.voice_quality.CYCLE_NAMES`, ``FRAME_NAMES``; not imported here:
#: building the parser stays cheap).
_VQ_COLUMNS = ("OQ", "ClQ", "SQ", "NAQ", "QOQ", "H1H2_db", "hrf_childers_db", "hrf_amplitude_db")
#: The columns of ``--csv``, units in the names (s, Hz, dB; the quotients have none).
CSV_COLUMNS = ("file", "frame", "t_s", "voiced", "f0_hz", "F1_hz", "F2_hz", "F3_hz", "F4_hz",
               *_VQ_COLUMNS)
#: With many inputs, the name of each one's output file in the folder an option names.
_PER_FILE = {"out": ("--out", ".npz", (".npz",)),
             "flow_wav": ("--flow-wav", ".flow.wav", (".wav",)),
             "plot": ("--plot", ".png", None)}
#: Simulated time of a coupled run (s): the analysis needs 0.1 s; 10 s is minutes of work.
_DURATION_S = (0.1, 10.0)


def register(sub) -> None:
    p = sub.add_parser(
        "iaif",
        help="IAIF of a coupled run (formants and glottal flow from the mouth signal, against "
        "the model: Table 4.1, Fig. 4.2), or of a recording FILE.wav",
    )
    p.add_argument(
        "file",
        nargs="*",
        type=Path,
        default=None,
        metavar="FILE.wav",
        help="recordings to analyse (voicing, F0, frame-wise IAIF), one or many; without one, "
        "a coupled run",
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
    f = p.add_argument_group("recording (with FILE.wav; --fs also without)")
    add_recording_options(f, method=DEFAULT_METHOD, lip=f"{DEFAULT_LIP:g}",
                          fs_help=", also of a coupled run")
    add_egg_options(f)
    f.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FLOW.npz",
        help="the signal, flow and flow derivative (arrays t, signal, flow, flow_derivative, "
        "fs); with many FILE.wav a folder (NAME.npz for each)",
    )
    f.add_argument(
        "--flow-wav",
        type=Path,
        default=None,
        metavar="FLOW.wav",
        help="the recovered flow as 16-bit WAV at the analysis rate; with many FILE.wav a "
        "folder (NAME.flow.wav for each)",
    )
    f.add_argument(
        "--csv",
        type=Path,
        default=None,
        metavar="TABLE.csv",
        help="the per-frame table, one row per file and frame: " + ",".join(CSV_COLUMNS),
    )
    p.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE.png",
        help="recovered against model flow (Fig. 4.2); for FILE.wav: waveform, flow, its "
        "derivative and the spectrum with the all-pole envelope; with many FILE.wav a folder "
        "(NAME.png for each)",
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
    if args.file:
        return _iaif_files(args)
    given = [o for o in _FILE_ONLY if getattr(args, o) is not None]
    if given:
        names = ", ".join("--" + o.replace("_", "-") for o in given)
        raise ParameterError(f"{names} apply to a recording: give FILE.wav")
    from ..analysis.iaif import flow_agreement, simulation_iaif
    from ..engines import simulate
    from ..presets import get_preset
    from ..progress import ProgressBar
    from ..tract.geometry import load
    from ..tract.resonances import resistive

    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    args.fs = check_fs(args.fs)
    lo, hi = _DURATION_S
    if not (math.isfinite(args.duration) and lo < args.duration <= hi):
        raise ParameterError(
            f"--duration {args.duration:g} s must lie in ({lo:g}, {hi:g}] s: "
            "the second half is analysed, and longer runs take minutes"
        )
    model = get_preset(args.preset).with_(geometry=load(args.geometry))
    sim = simulate(model, duration=args.duration, progress=ProgressBar())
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


def sample_round(t: float, fs: float) -> float:
    """``t`` (s) rounded to the sample period of ``fs`` Hz: to 10^−⌈log10 fs⌉ s, the coarsest
    decimal step finer than one sample (0.1 ms at 10 kHz, 10 µs at 16 or 44.1 kHz), so that
    a frame time prints as 0.12, not 0.12000000000000001, and never moves by half a sample."""
    return round(float(t), max(int(math.ceil(math.log10(fs))), 0))


def _per_file_targets(args, files: list) -> list[dict]:
    """For each input, ``{option name on args: its output path}``: the path as given with
    one input; with many, a file per input in the folder each of --out, --flow-wav, --plot
    names (NAME.npz, NAME.flow.wav, NAME.png). Raises :class:`ParameterError` before any
    work when such a path is not a folder, or two inputs share a name."""
    if len(files) == 1:
        return [{k: getattr(args, k) for k in _PER_FILE if getattr(args, k) is not None}]
    targets: list[dict] = [{} for _ in files]
    for key, (option, suffix, suffixes) in _PER_FILE.items():
        folder = getattr(args, key)
        if folder is None:
            continue
        folder = Path(folder)
        looks_like_file = folder.suffix.lower() in (suffixes or PLOT_SUFFIXES)
        if (folder.exists() and not folder.is_dir()) or (looks_like_file and not folder.is_dir()):
            raise ParameterError(
                f"{option} {folder} is not a folder: with {len(files)} input files {option} "
                f"names a folder, and each file's output is written into it as NAME{suffix} "
                f"(e.g. {folder / (Path(files[0]).stem + suffix)}); give a folder, or one "
                "FILE.wav")
        seen: dict[str, Path] = {}
        for k, f in enumerate(files):
            stem = Path(f).stem
            if stem in seen:
                raise ParameterError(
                    f"{seen[stem]} and {f} both give {option} {folder / (stem + suffix)}: "
                    "inputs written into one folder need different names")
            seen[stem] = Path(f)
            targets[k][key] = folder / (stem + suffix)
    return targets


def _iaif_files(args) -> int:
    """``casvoice iaif FILE.wav [FILE.wav ...]``: voicing, F0 and frame-wise IAIF of each
    recording; one JSON object for one input, ``{"files": [...]}`` for many."""
    from ..errors import DataFileError
    from ..progress import ProgressBar

    files = list(args.file)
    many = len(files) > 1
    if many and args.egg is not None:
        raise ParameterError(
            f"--egg {args.egg} names the EGG of one recording, but {len(files)} files were "
            "given: analyse that recording alone (casvoice iaif FILE.wav --egg EGG.wav), or "
            "use --egg-channel K for files that hold their EGG")
    outputs = Outputs(inputs=[*((f, "FILE.wav") for f in files), (args.egg, "--egg")])
    targets = _per_file_targets(args, files)
    for paths in targets:
        for key, path in paths.items():
            option, _, suffixes = _PER_FILE[key]
            outputs.add(path, option, suffixes or PLOT_SUFFIXES)
    outputs.add(args.csv, "--csv", (".csv",))
    opts = recording_options(args, lip=DEFAULT_LIP, method=DEFAULT_METHOD)
    results, texts, rows = [], [], []
    with outputs:
        # the bar only for many files, on a terminal (the default display's rule)
        with ProgressBar(delay=0.0).open(len(files) if many else 0, "iaif") as bar:
            for k, path in enumerate(files):
                if many:
                    bar.update(k, f"{Path(path).name}")
                try:
                    out, text, table = _iaif_file(path, args, opts, outputs, targets[k])
                except (ParameterError, DataFileError) as exc:
                    if not many or str(path) in str(exc):
                        raise
                    raise type(exc)(f"{path}: {exc}") from None
                results.append(out)
                texts.append(text)
                rows += table
            if many:
                bar.update(len(files), "done")
        if args.csv is not None:
            outputs.write(args.csv, lambda tmp: _write_csv(tmp, rows))
    if args.csv is not None:
        for out in results:  # every file's object names the table its rows are in
            out["csv"] = str(args.csv)
    lines = texts + ([f"wrote {args.csv} ({len(rows)} frames of {len(files)} file"
                      f"{'s' if many else ''})"] if args.csv is not None else [])
    result = {"files": results} if many else results[0]
    if many and args.csv is not None:
        result["csv"] = str(args.csv)
    emit(result, args.json, "\n".join(lines))
    return 0


def _write_csv(path, rows: list[dict]) -> None:
    """The per-frame table: :data:`CSV_COLUMNS`, an empty cell where a value is missing."""
    import csv

    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: "" if r[k] is None else r[k] for k in CSV_COLUMNS})


def _frame_rows(path, audio, res, vq) -> list[dict]:
    """One row of :data:`CSV_COLUMNS` per frame of ``res``: the frame's centre (s in the
    file, rounded to the sample period), voicing and F0; on a voiced frame its first four
    formants (Hz), the median of each per-cycle quotient over the whole pulses whose
    closure lies in the frame (its ``frame_s`` around the centre), and the flow-spectrum
    measures of the frame (:func:`casvoice.analysis.voice_quality.frame_values`)."""
    import numpy as np

    from ..analysis.voice_quality import CYCLE_NAMES, FRAME_NAMES, frame_values

    vc = res.voicing
    per_frame = frame_values(res.flow, res.fs, vc)
    gci = vq.instants.gci_s
    formants = iter(res.frame_formants_hz)  # one row per voiced frame, in order

    def num(v):
        return None if v is None or not np.isfinite(v) else float(v)

    rows = []
    for i, (t, voiced, f0) in enumerate(zip(vc.t_s, vc.voiced, vc.f0_hz)):
        r = dict.fromkeys(CSV_COLUMNS)
        r.update(file=str(path), frame=i, t_s=sample_round(audio.start + t, res.fs),
                 voiced=int(bool(voiced)))
        if voiced:
            r["f0_hz"] = num(f0)
            for n, f in enumerate(next(formants), 1):
                r[f"F{n}_hz"] = num(f)
            inside = np.abs(gci - t) <= vc.frame_s / 2
            for name in CYCLE_NAMES:
                v = vq.cycles[name][inside]
                v = v[np.isfinite(v)]
                r[name] = float(np.median(v)) if len(v) else None
            for name in FRAME_NAMES:
                r[name] = num(per_frame[name][i])
        rows.append(r)
    return rows


def _iaif_file(path, args, opts, outputs: Outputs, targets: dict):
    """One recording of ``casvoice iaif``: ``(JSON object, text, CSV rows)``; its output
    files (``targets``: option name → path) rendered into ``outputs``."""
    import dataclasses

    channels = resolve_channels(path, args, opts)
    opts = dataclasses.replace(opts, channel=channels.sound)

    from ..analysis.speech import speech_iaif
    from ..analysis.voice_quality import voice_quality

    audio = read_recording(path, opts)
    res = speech_iaif(audio.samples, audio.rate, **opts.iaif_options(audio))
    vq = voice_quality(res.flow, res.fs, res.voicing)
    _, egg_block, egg_notes = egg_of(path, channels, audio, opts, args, vq.instants)
    notes = ([channels.detected] if channels.detected else []) + audio.notes + res.notes
    notes += egg_notes
    frames = res.voicing.frames()
    for fr in frames:
        fr["t_s"] = sample_round(audio.start + fr["t_s"], res.fs)
    out = {
        **audio_fields(path, audio),
        "f0_hz": res.f0_hz,
        "formants_hz": res.formants_hz.tolist(),
        "bandwidths_hz": res.bandwidths_hz.tolist(),
        "voiced_frames": res.voiced_frames,
        "clipped_share": audio.clipped_share,
        "polarity_flipped": res.flipped,
        "method": res.method,
        "notes": notes,
        "frames": frames,
        "gci_s": (audio.start + vq.instants.all_gci_s).tolist(),
        "goi_s": (audio.start + vq.instants.goi_s).tolist(),
        "voice_quality": vq.median(),
        "voice_quality_iqr": vq.iqr(),
        "egg": egg_block,
    }
    t = audio.t
    if "out" in targets:
        import numpy as np

        def write_npz(tmp):
            np.savez(
                tmp,
                t=t,
                signal=res.signal,
                flow=res.flow,
                flow_derivative=res.flow_derivative,
                fs=res.fs,
            )

        outputs.write(targets["out"], write_npz)
        out["out"] = str(targets["out"])
    if "flow_wav" in targets:
        from ..analysis.spectra import write_wav

        rate = int(round(res.fs))
        outputs.write(
            targets["flow_wav"], lambda tmp: write_wav(tmp, t, res.flow, 1.0 / res.fs, rate=rate)
        )
        out["flow_wav"] = str(targets["flow_wav"])
    if "plot" in targets:
        fig = _recording_figure(audio, res, vq.instants)
        outputs.write(targets["plot"], lambda tmp: save_figure(fig, tmp))
        out["plot"] = str(targets["plot"])
    ch = "mean of channels" if audio.channel == "mean" else f"channel {audio.channel}"
    lines = [channels.detected] if channels.detected else []
    lines += [
        f"IAIF of {path} ({ch}, {out['start_s']:.3f}–{out['end_s']:.3f} s, "
        f"{audio.rate:g} Hz): {res.voiced_frames} of {len(frames)} frames voiced",
        f"  F0 = {res.f0_hz:.1f} Hz (median over voiced frames)",
    ]
    lines += [
        f"  F{k} = {f:7.1f} Hz   bandwidth {b:6.1f} Hz"
        for k, (f, b) in enumerate(zip(res.formants_hz, res.bandwidths_hz), 1)
    ]
    med, iqr = out["voice_quality"], out["voice_quality_iqr"]
    lines.append(
        f"  {len(out['gci_s'])} glottal closures, {len(vq.instants)} whole pulses; median (IQR):"
    )
    lines += [f"    {k:16s} {med[k]:8.3f}  ({iqr[k]:.3f})" for k in med if med[k] is not None]
    if egg_block is not None:
        lines += _egg_lines(egg_block)
    lines += [f"  note: {n}" for n in notes if n != channels.detected]
    lines += [f"wrote {out[k]}" for k in ("out", "flow_wav", "plot") if k in out]
    rows = _frame_rows(path, audio, res, vq) if args.csv is not None else []
    return out, "\n".join(lines), rows


def _egg_lines(block: dict) -> list[str]:
    """The text-mode lines of the JSON block ``egg``."""
    oq, cq = block["oq"], block["cq"]
    src = block["source"]
    where = f"channel {src['channel']}" if "channel" in src else src["file"]
    lines = [f"  EGG ({where}, {block['polarity']} polarity): {block['cycles']} cycles, F0 "
             f"{block['f0_hz']:.1f} Hz; OQ {oq['median']:.3f} ({oq['q1']:.3f}–{oq['q3']:.3f}), "
             f"CQ at {cq['criterion']} {cq['median']:.3f} ({cq['q1']:.3f}–{cq['q3']:.3f})"]
    if block.get("delay_s") is not None:
        lines.append(f"    the sound's closures come {block['delay_s'] * 1e3:.2f} ms after the "
                     "EGG's")
    cmp = block.get("acoustic_vs_egg")
    if cmp:
        def med(d, unit):
            return "–" if d["median"] is None else f"{d['median']:+.3f}{unit}"

        lines.append(
            f"    acoustic − EGG over {cmp['matched_cycles']} of {cmp['egg_cycles']} cycles: "
            f"GCI {med(cmp['gci_error_ms'], ' ms')}, GOI {med(cmp['goi_error_ms'], ' ms')}, "
            f"OQ {med(cmp['oq_error'], '')}")
    return lines


#: Longest file path (characters) a recording figure's title shows: about half the width of
#: the 7 in figure at 8 pt, so that the flags after it (polarity flipped) fit too.
TITLE_PATH_CHARS = 60


def _title_path(path: str, limit: int = TITLE_PATH_CHARS) -> str:
    """``path`` as a figure title shows it: whole up to ``limit`` characters, else its last
    ``limit`` − 1 after an ellipsis (the file's name is the end that tells files apart)."""
    return path if len(path) <= limit else "…" + path[-(limit - 1):]


def _recording_figure(audio, res, instants=None, span: float = 0.05):
    """The waveform, the recovered flow and its derivative over ``span`` s around the most
    periodic voiced frame, with the detected glottal closures (GCI, solid) and openings (GOI,
    dotted) of ``instants`` marked, and that frame's spectrum with its all-pole envelope (the
    tract estimate of ``res.method``: IAIF or QCP). The title's F0 and formants are the
    medians over the voiced frames; the spectrum and envelope are of the one frame drawn.

    Units: the signal in full scale (the file's samples, integers divided by their full
    scale), the flow in the signal's units integrated (arbitrary, as any inverse filter's
    without a calibrated microphone), its derivative per sample; the spectrum in dB re the
    frame's strongest bin."""
    import numpy as np
    from scipy import signal

    from .. import plots

    plt = plots.plt
    vc = res.voicing
    voiced = np.flatnonzero(vc.voiced)
    i = int(voiced[np.argmin(vc.aperiodicity[voiced])])
    fs = res.fs
    centre = int(round(vc.t_s[i] * fs))
    half = int(round(span * fs / 2))
    lo, hi = max(centre - half, 0), min(centre + half, len(res.signal))
    tt = (audio.start + np.arange(lo, hi) / fs) * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(7, 8.5), constrained_layout=True)
    for ax, y, label in zip(
        axes[:3],
        (res.signal, res.flow, res.flow_derivative),
        ("sound pressure (full scale)", "glottal flow (a.u., mean removed)",
         "flow derivative (a.u. per sample)"),
    ):
        seg = y[lo:hi]
        ax.plot(tt, seg - (np.mean(seg) if y is res.flow else 0), lw=0.8)
        ax.set_ylabel(label, fontsize=8)
        ax.set_xlabel("time in the file (ms)", fontsize=8)
    if instants is not None:
        t0, t1 = tt[0], tt[-1]
        for times, style, name in ((instants.all_gci_s, "-", "GCI"), (instants.goi_s, ":", "GOI")):
            ms = (audio.start + np.asarray(times)) * 1e3
            ms = ms[(ms >= t0) & (ms <= t1)]
            for ax in axes[1:3]:
                for k, v in enumerate(ms):
                    ax.axvline(
                        v,
                        color="C3",
                        lw=0.7,
                        ls=style,
                        label=name if (k == 0 and ax is axes[1]) else None,
                    )
        if axes[1].get_legend_handles_labels()[0]:
            # outside the axes, right: the flow's peaks and closures stay visible
            axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    method = {"qcp": "QCP", "iaif": "IAIF"}.get(res.method, res.method)
    # two lines, the file's path cut to its end: on one line a path and the medians ran past
    # both edges of the figure
    axes[0].set_title(
        _title_path(str(audio.path)) + (" (polarity flipped)" if res.flipped else "")
        + f"\nF0 {res.f0_hz:.1f} Hz, formants "
        + ", ".join(f"{f:.0f}" for f in res.formants_hz)
        + f" Hz ({method}; medians over {res.voiced_frames} voiced frames)",
        fontsize=8,
    )
    frame = int(round(vc.frame_s * fs))
    s0 = max(centre - frame // 2, 0)
    x = res.signal[s0 : s0 + frame]
    f, P = signal.periodogram(x, fs=fs, window="hann")
    with np.errstate(divide="ignore"):
        level = 10 * np.log10(P / P.max())
    fa, h = signal.freqz([1.0], res.vocal_tract[i], worN=1024, fs=fs)
    env = 20 * np.log10(np.abs(h))
    env += level.max() - env.max()
    ax = axes[3]
    at = 1e3 * (audio.start + vc.t_s[i])
    ax.plot(f, level, lw=0.7, label=f"spectrum of the frame at {at:.0f} ms")
    ax.plot(fa, env, lw=1.5, label=f"all-pole envelope ({method} tract of that frame)")
    ax.set_ylim(max(level.min(), -90), 5)
    ax.set_xlabel("frequency (Hz)", fontsize=8)
    ax.set_ylabel("level (dB re the frame's maximum)", fontsize=8)
    ax.set_title(f"one {1e3 * vc.frame_s:.0f} ms frame, the most periodic one", fontsize=8)
    ax.legend(fontsize=7, loc="best")
    return fig
