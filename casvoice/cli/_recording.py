"""The options of a recording, shared by ``casvoice iaif FILE.wav`` and ``casvoice fit
FILE.wav``: one parser (:func:`add_recording_options`), one validation before any work
(:func:`recording_options`), then the checks against the file's own header (its rate,
channels and band, :func:`read_recording`) before its samples are read.

Bounds, with their reasons:

* ``--fs`` (Hz): 4 kHz … 192 kHz, and at most 2 × max(the file's rate, 10 kHz)
  (:func:`casvoice.analysis.audio.max_analysis_rate`): below 4 kHz no second formant is
  seen; above, resampling adds samples but no information (0.5 s at 1 GHz is 4 GB).
* ``--fmin``, ``--fmax`` (Hz): 40 ≤ fmin < fmax ≤ 2000 and fmax below half of both the
  analysis rate and the file's rate: YIN's 40 ms frame must hold 1.5 periods of the lowest
  F0 searched (37.5 Hz), 2 kHz is above the highest sung F0s, and an F0 above the file's
  band cannot be in it.
* ``--order``, ``--glottis-order``: 1 … 60 poles (the default 2 fs/2000 + 4 is 14 at
  10 kHz; 60 are a pole pair per 170 Hz of a 10 kHz analysis' band, far more than it holds
  formants).
* ``--lip``: (0, 1]; ``--channel``: 0 … 65534 (a WAV file holds at most 65535), then below
  the file's count; ``--start``, ``--end`` (s): finite, start ≥ 0, end > start, then
  inside the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import DataFileError, ParameterError

#: The recording options' names on ``args`` (``None`` when not given).
NAMES = ("channel", "start", "end", "fs", "order", "glottis_order", "lip", "method", "fmin", "fmax")
#: Defaults of the F0 search range (Hz).
FMIN_HZ, FMAX_HZ = 60.0, 500.0
#: Bounds of the analysis rate (Hz) and of the F0 search range (Hz).
FS_MIN_HZ, FS_MAX_HZ = 4000.0, 192000.0
F0_LOW_HZ, F0_HIGH_HZ = 40.0, 2000.0
#: Largest LPC order, and the largest channel index a WAV file can have.
MAX_ORDER = 60
MAX_CHANNEL = 65534
_METHOD_HELP = {"iaif": "IAIF", "qcp": "quasi-closed-phase analysis (QCP)"}
#: The one default analysis of a recording, for ``iaif FILE`` and ``fit FILE`` alike: QCP
#: with exact integration, chosen by the scores against the EGG of real voices
#: (``docs/egg-scores.md``, ``benchmarks/egg_scores.py``).
DEFAULT_METHOD, DEFAULT_LIP = "qcp", 1.0


def add_recording_options(group, *, method: str, lip: str, fs_help: str = "") -> None:
    """Add --channel, --start, --end, --fs, --order, --glottis-order, --lip, --method,
    --fmin, --fmax to the parser (or group) ``group``; ``method``: the default tract
    estimate; ``lip``: the help of the default lip coefficient."""
    group.add_argument(
        "--channel",
        type=int,
        default=None,
        metavar="K",
        help="channel, 0-based (default the mean of the channels)",
    )
    group.add_argument("--start", type=float, default=None, metavar="S", help="start in s")
    group.add_argument("--end", type=float, default=None, metavar="E", help="end in s")
    group.add_argument(
        "--fs",
        type=float,
        default=None,
        metavar="HZ",
        help=f"analysis rate in Hz (10000{fs_help}; 4000 … 192000, and at most "
        "2 × max(the file's rate, 10000))",
    )
    group.add_argument(
        "--order",
        type=int,
        default=None,
        metavar="N",
        help=f"tract LPC order (2 fs/2000 + 4; 1 … {MAX_ORDER})",
    )
    group.add_argument(
        "--glottis-order",
        type=int,
        default=None,
        metavar="G",
        help=f"glottal LPC order of the 2nd pass (2 fs/4000; 1 … {MAX_ORDER})",
    )
    group.add_argument(
        "--lip",
        type=float,
        default=None,
        help=f"lip-radiation coefficient in (0, 1] ({lip}); 1 integrates exactly",
    )
    other = "qcp" if method == "iaif" else "iaif"
    group.add_argument(
        "--method",
        choices=(method, other),
        default=None,
        help=f"the tract estimate: {_METHOD_HELP[method]} (default) or {_METHOD_HELP[other]}",
    )
    group.add_argument(
        "--fmin",
        type=float,
        default=None,
        metavar="HZ",
        help=f"lowest F0 searched, Hz ({FMIN_HZ:g}; at least {F0_LOW_HZ:g})",
    )
    group.add_argument(
        "--fmax",
        type=float,
        default=None,
        metavar="HZ",
        help=f"highest F0 searched, Hz ({FMAX_HZ:g}; at most {F0_HIGH_HZ:g})",
    )


@dataclass
class RecordingOptions:
    """The validated recording options (the defaults filled in): channel (None: the mean),
    start, end (s or None), fs (Hz), order, glottis_order (None: the default), lip, method,
    fmin, fmax (Hz)."""

    channel: int | None
    start: float | None
    end: float | None
    fs: float
    order: int | None
    glottis_order: int | None
    lip: float
    method: str
    fmin: float
    fmax: float

    def iaif_options(self, audio) -> dict:
        """The keywords of :func:`casvoice.analysis.speech.speech_iaif` for ``audio``."""
        return {
            "vt_order": self.order,
            "glottis_order": self.glottis_order,
            "lip": self.lip,
            "method": self.method,
            "fmin": self.fmin,
            "fmax": self.fmax,
            "band_hz": audio.band_hz,
        }


def _finite(option: str, v: float, unit: str = "") -> float:
    if not math.isfinite(v):
        of = f" of {unit}" if unit else ""
        raise ParameterError(f"{option} must be a finite number{of}, got {v}")
    return float(v)


def check_fs(fs: float | None) -> float:
    """The analysis rate ``--fs`` (Hz; default 10000), checked against its fixed bounds."""
    fs = 10000.0 if fs is None else _finite("--fs", fs, "Hz")
    if not FS_MIN_HZ <= fs <= FS_MAX_HZ:
        raise ParameterError(
            f"--fs must lie in {FS_MIN_HZ:g} … {FS_MAX_HZ:g} Hz, got {fs:g}: below, the "
            "second formant is out of the band; above, resampling adds samples but no "
            "information"
        )
    return fs


def recording_options(args, *, lip: float, method: str) -> RecordingOptions:
    """Validate the recording options of ``args`` (module text) before any work; ``lip``
    and ``method`` are the command's defaults. Raises :class:`ParameterError` naming the
    option, its unit and bound."""
    fs = check_fs(args.fs)
    if args.channel is not None and not 0 <= args.channel <= MAX_CHANNEL:
        raise ParameterError(
            f"--channel must lie in 0 … {MAX_CHANNEL}, got {args.channel} "
            "(0-based; a WAV file holds at most 65535 channels)"
        )
    start = None if args.start is None else _finite("--start", args.start, "s")
    end = None if args.end is None else _finite("--end", args.end, "s")
    if start is not None and start < 0:
        raise ParameterError(
            f"--start must be at least 0 s, got {start:g} (s from the file's start)"
        )
    if end is not None and end <= 0:
        raise ParameterError(f"--end must be positive, got {end:g} s (s from the file's start)")
    if start is not None and end is not None and end <= start:
        raise ParameterError(f"--end must come after --start, got {end:g} s and {start:g} s")
    for name in ("order", "glottis_order"):
        v = getattr(args, name)
        if v is not None and not 1 <= v <= MAX_ORDER:
            raise ParameterError(
                f"--{name.replace('_', '-')} must lie in 1 … {MAX_ORDER}, got {v} "
                "(poles of the all-pole fit)"
            )
    lip_v = lip if args.lip is None else _finite("--lip", args.lip)
    if not 0 < lip_v <= 1:
        raise ParameterError(
            f"--lip must lie in (0, 1], got {lip_v:g} (the lip radiation "
            "1 − lip z⁻¹; 1 integrates exactly)"
        )
    fmin = FMIN_HZ if args.fmin is None else _finite("--fmin", args.fmin, "Hz")
    fmax = FMAX_HZ if args.fmax is None else _finite("--fmax", args.fmax, "Hz")
    if fmin < F0_LOW_HZ:
        raise ParameterError(
            f"--fmin must be at least {F0_LOW_HZ:g} Hz, got {fmin:g}: the "
            "40 ms analysis frame must hold 1.5 periods of the lowest F0"
        )
    if fmax > F0_HIGH_HZ:
        raise ParameterError(
            f"--fmax must be at most {F0_HIGH_HZ:g} Hz (above the highest sung F0s), got {fmax:g}"
        )
    if not fmin < fmax:
        raise ParameterError(f"--fmin must be below --fmax, got {fmin:g} and {fmax:g} Hz")
    if not fmax < fs / 2:
        raise ParameterError(
            f"--fmax must be below half the analysis rate --fs {fs:g} Hz, got {fmax:g} Hz"
        )
    return RecordingOptions(
        args.channel,
        start,
        end,
        fs,
        args.order,
        args.glottis_order,
        lip_v,
        args.method or method,
        fmin,
        fmax,
    )


def read_recording(path, opts: RecordingOptions):
    """The :class:`~casvoice.analysis.audio.Audio` of ``path`` under ``opts``: the header
    read first, and the options that depend on the file (``--fs`` against its rate,
    ``--fmax`` against its band, ``--channel`` against its channels) checked against it
    before the samples are read and resampled."""
    from ..analysis.audio import max_analysis_rate, read_audio, wav_header

    header = wav_header(path)
    if header.rate:  # RF64 files: read_audio checks the rate once SciPy has read it
        limit = max_analysis_rate(header.rate)
        if opts.fs > limit:
            raise ParameterError(
                f"--fs {opts.fs:g} Hz is above {limit:g} Hz, the limit for {path} at "
                f"{header.rate} Hz: at most twice the file's rate or 20000 Hz, whichever is "
                "higher (resampling higher adds samples but no information)"
            )
        if not opts.fmax < header.rate / 2:
            raise ParameterError(
                f"--fmax {opts.fmax:g} Hz is not below {header.rate / 2:g} Hz, half the rate "
                f"of {path}: an F0 above the recording's band cannot be found in it"
            )
        if opts.channel is not None and opts.channel >= header.channels:
            n = header.channels
            raise ParameterError(
                f"--channel {opts.channel} out of range: {path} has {n} channel"
                f"{'s' if n > 1 else ''} (0–{n - 1})"
            )
    return read_audio(path, channel=opts.channel, start=opts.start, end=opts.end, rate=opts.fs)


# --- the electroglottograph ---------------------------------------------------------------


def add_egg_options(group) -> None:
    """Add --egg-channel, --egg and --egg-criterion to the parser (or group) ``group``."""
    group.add_argument(
        "--egg-channel",
        type=int,
        default=None,
        metavar="K",
        help="the channel (0-based) that holds an electroglottograph (EGG): its closures, "
        "openings, open and contact quotients, and the acoustic ones measured against them "
        "(default: a channel that looks like an EGG, in a 2-channel file without --channel)",
    )
    group.add_argument(
        "--egg",
        type=Path,
        default=None,
        metavar="EGG.wav",
        help="the EGG in a separate file, recorded with FILE.wav (the same span is read)",
    )
    group.add_argument(
        "--egg-criterion",
        default="35%",
        metavar="LEVEL",
        help="the contact quotient's criterion level: 25%%, 35%% (default), 3:7, or N%%",
    )


@dataclass
class Channels:
    """Which channels a recording command reads: ``sound`` (int, or None for the mean),
    ``egg`` (int or None), ``egg_file`` (a separate EGG file or None), and ``detected``: a
    sentence when the EGG channel was found by :func:`casvoice.analysis.egg.looks_like_egg`
    (the features it used), else None."""

    sound: int | None
    egg: int | None = None
    egg_file: Path | None = None
    detected: str | None = None


def resolve_channels(path, args, opts: RecordingOptions) -> Channels:
    """The sound and EGG channels of the recording ``path`` under ``args``.

    An explicit ``--channel`` or ``--egg-channel`` always wins. Without either (and
    without ``--egg``), a 2-channel file is screened: a channel that passes the EGG test
    (one sharp dEGG closure peak per regular cycle, a smooth waveform) is never averaged
    into the sound, but read as the EGG, and the other channel is the sound. Raises
    :class:`ParameterError` for contradicting options."""
    from ..analysis.audio import read_audio, wav_header

    egg_ch, egg_file = getattr(args, "egg_channel", None), getattr(args, "egg", None)
    if egg_ch is not None and egg_file is not None:
        raise ParameterError("--egg-channel and --egg both name an EGG: give one")
    if egg_ch is not None and not 0 <= egg_ch <= MAX_CHANNEL:
        raise ParameterError(f"--egg-channel must lie in 0 … {MAX_CHANNEL}, got {egg_ch}")
    contact_criterion_of(args)
    header = wav_header(path)
    n = header.channels
    if egg_ch is not None:
        if n and egg_ch >= n:
            raise ParameterError(
                f"--egg-channel {egg_ch} out of range: {path} has {n} channel"
                f"{'s' if n > 1 else ''} (0–{n - 1})"
            )
        if opts.channel is not None and opts.channel == egg_ch:
            raise ParameterError(f"--channel and --egg-channel both name channel {egg_ch}: the "
                                 "sound and the EGG are different channels")
        sound = opts.channel
        if sound is None:
            if n != 2:
                raise ParameterError(f"{path} has {n} channels: name the sound's with --channel")
            sound = 1 - egg_ch
        return Channels(sound, egg=egg_ch)
    if egg_file is not None or opts.channel is not None or n != 2:
        return Channels(opts.channel, egg_file=egg_file)
    from ..analysis.egg import looks_like_egg

    found = []
    for k in range(2):
        x = read_audio(path, channel=k, start=opts.start, end=opts.end).samples
        ok, why = looks_like_egg(x, header.rate or 1.0, fmin=opts.fmin, fmax=opts.fmax)
        if ok:
            found.append((k, why))
    if len(found) != 1:  # neither, or both (no sound to analyse): the mean, as before
        return Channels(None)
    k, why = found[0]
    return Channels(1 - k, egg=k, detected=f"channel {k} looks like an EGG ({why}): read as "
                    f"the EGG, channel {1 - k} as the sound")


def contact_criterion_of(args) -> str:
    """The validated ``--egg-criterion`` (its name)."""
    from ..analysis.egg import contact_criterion

    return contact_criterion(getattr(args, "egg_criterion", "35%"))[0]


#: |median acoustic OQ − EGG OQ| above which a note says the acoustic openings are off.
OQ_DISAGREEMENT = 0.1


def egg_of(path, channels: Channels, audio, opts: RecordingOptions, args, instants=None):
    """``(EggAnalysis, the JSON block "egg", notes)`` of the EGG of ``channels`` over the
    span of ``audio`` (None, None, [] without one). With the acoustic ``instants`` (a
    :class:`~casvoice.analysis.gci.GlottalInstants` of the recovered flow, s from the span's
    start), the delay of the sound after the EGG's closures and the acoustic GCI, GOI and OQ
    against the EGG's (``"acoustic_vs_egg"``), with a note where the acoustic OQ is more
    than :data:`OQ_DISAGREEMENT` off. Times in the block are in s from the file's start, EGG
    time (not delay-corrected)."""
    from ..analysis.audio import read_audio
    from ..analysis.egg import compare_with_egg, egg_analysis, egg_delay

    if channels.egg is None and channels.egg_file is None:
        return None, None, []
    source = path if channels.egg_file is None else channels.egg_file
    # the span as the user gave it: the same first sample as the sound's (the sound's own
    # duration is that of its resampled copy, which may end a fraction of a sample later)
    where = (f"channel {channels.egg}" if channels.egg_file is None
             else f"{channels.egg_file}")
    try:
        egg_audio = read_audio(source,
                               channel=channels.egg if channels.egg_file is None else None,
                               start=opts.start, end=opts.end)
        egg = egg_analysis(egg_audio.samples, egg_audio.rate, fmin=opts.fmin, fmax=opts.fmax,
                           criterion=contact_criterion_of(args))
    except DataFileError as exc:
        raise DataFileError(f"the EGG ({where} of {source}): {exc}") from None
    except ParameterError as exc:  # a span the EGG file does not hold
        raise ParameterError(f"the EGG ({where}): {exc}") from None
    t0 = egg_audio.start
    block = egg.summary()
    block["gci_s"] = [t0 + t for t in block["gci_s"]]
    block["goi_s"] = [None if t is None else t0 + t for t in block["goi_s"]]
    block["source"] = ({"channel": channels.egg} if channels.egg_file is None
                       else {"file": str(channels.egg_file)})
    block["detected"] = channels.detected
    block["notes"] = list(egg.notes)
    block["delay_s"] = None
    notes = []
    if instants is not None and len(instants.all_gci_s):
        # both spans start at the same sample of the file: the times compare as they are
        try:
            block["delay_s"] = egg_delay(egg.all_gci_s, instants.all_gci_s)
            oq = (instants.gci_s - instants.goi_s) / instants.period_s
            cmp = compare_with_egg(egg, instants.gci_s, instants.goi_s, oq,
                                   delay_s=block["delay_s"])
            block["acoustic_vs_egg"] = cmp
            err = cmp["oq_error"]["median"]
            if err is not None and abs(err) > OQ_DISAGREEMENT:
                notes.append(
                    f"the acoustic open quotient is {err:+.2f} off the EGG's (median over "
                    f"{cmp['matched_cycles']} cycles): the recovered flow's openings are not "
                    "reliable here; the EGG's OQ "
                    f"{block['oq']['median']:.2f} is the contact truth"
                )
        except ParameterError as exc:
            notes.append(f"the acoustic instants could not be compared with the EGG: {exc}")
    return egg, block, notes
