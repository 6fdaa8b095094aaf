"""Reading recorded audio for analysis (issue 10 §1): any WAV file that ``scipy.io.wavfile``
reads, one channel or the mean of them, a time span, resampled to the analysis rate.

Normalisation to [−1, 1]: integer samples are divided by their full scale (2^(b−1) for
int16/int32/int64, uint8 centred on 128 first); float samples are kept, unless their peak
exceeds 1, when they are divided by it (with a note).

Clipping: a sample counts as clipped when it sits at the full scale — an integer sample at
the extreme code of its type (±1 code), a float sample at |x| ≥ 0.999 (or within 0.1 % of
the peak of a float file that exceeds 1). The share of clipped samples is reported on every
read; above :data:`CLIP_NOTE` a note says so, above :data:`CLIP_LIMIT` the file is refused.
Why 10 %: clipping in a usable speech recording touches only the highest peaks of the loudest
vowels, well under 1 % of the samples; once a tenth of the samples is flattened, most glottal
cycles of the voiced part have lost their peaks, and an all-pole fit (IAIF) of such a
waveform returns a clipping artefact rather than a tract.

Silence: a selection whose RMS is below :data:`SILENCE_RMS` (−80 dBFS, about 3 codes of
16-bit dither) is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..errors import DataFileError, ParameterError

#: Shares of clipped samples: a note above CLIP_NOTE, a DataFileError above CLIP_LIMIT.
CLIP_NOTE = 0.001
CLIP_LIMIT = 0.10
#: RMS (re full scale) below which a selection is silent.
SILENCE_RMS = 1e-4
#: Shortest selection accepted (s): one 40 ms analysis frame and the filters' start-up.
MIN_DURATION = 0.1


@dataclass
class Audio:
    """samples: float64 in [−1, 1]; rate: Hz; channel: the channel used (0-based) or
    ``"mean"``; duration: s; start: time of the first sample in the file (s); notes: what was
    done to the file (mean of channels, resampling, rescaling, clipping); clipped_share: the
    share of clipped samples in the selection (0 … 1); path: the file."""

    samples: np.ndarray
    rate: float
    channel: int | str
    duration: float
    start: float = 0.0
    notes: list[str] = field(default_factory=list)
    clipped_share: float = 0.0
    path: str = ""
    channels: int = 1

    @property
    def t(self) -> np.ndarray:
        """Sample times in the file (s)."""
        return self.start + np.arange(len(self.samples)) / self.rate


def _normalise(data: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(samples in [−1, 1], clipped mask, notes) of the raw array ``data``."""
    notes: list[str] = []
    kind = data.dtype.kind
    if kind == "u":
        info = np.iinfo(data.dtype)
        mid = (int(info.max) + 1) // 2
        x = (data.astype(np.float64) - mid) / mid
        clipped = (data <= info.min + 1) | (data >= info.max - 1)
    elif kind == "i":
        info = np.iinfo(data.dtype)
        x = data.astype(np.float64) / -float(info.min)
        clipped = (data <= info.min + 1) | (data >= info.max - 1)
    elif kind == "f":
        x = data.astype(np.float64)
        if not np.all(np.isfinite(x)):
            raise DataFileError(f"{name}: the audio holds NaN or infinite samples")
        peak = float(np.max(np.abs(x))) if x.size else 0.0
        if peak > 1.0:
            x = x / peak
            notes.append(f"float samples up to {peak:.3g} of full scale: divided by their peak")
        clipped = np.abs(x) >= 0.999
    else:
        raise DataFileError(f"{name}: unsupported sample type {data.dtype} (not audio samples)")
    return x, clipped, notes


def _resample(x: np.ndarray, rate_in: float, rate_out: float) -> np.ndarray:
    from scipy import signal

    ratio = Fraction(rate_out / rate_in).limit_denominator(10000)
    if abs(float(ratio) * rate_in - rate_out) > 1e-6 * rate_out:
        raise ParameterError(f"cannot resample {rate_in:g} Hz to {rate_out:g} Hz exactly")
    return signal.resample_poly(x, ratio.numerator, ratio.denominator)


def read_audio(
    path,
    channel: int | None = None,
    start: float | None = None,
    end: float | None = None,
    rate: float | None = None,
    min_duration: float = MIN_DURATION,
) -> Audio:
    """Read the WAV file ``path`` into an :class:`Audio`.

    channel : the channel to use, 0-based; ``None`` takes the mean of the channels (a note
        says so when there are several)
    start, end : the span to keep, in s from the beginning of the file (default all)
    rate : the rate to resample to (Hz, ``scipy.signal.resample_poly``); default the file's
    min_duration : shortest span accepted (s)

    Raises :class:`DataFileError` for a file that is missing, not a WAV file, empty, shorter
    than ``min_duration``, silent or mostly clipped (the share is given), and
    :class:`ParameterError` for a channel out of range or a span outside the file.
    """
    from scipy.io import wavfile

    path = Path(path)
    name = str(path)
    if not path.exists():
        raise DataFileError(f"{name}: no such file")
    if path.is_dir():
        raise DataFileError(f"{name} is a folder, not a WAV file")
    try:
        file_rate, data = wavfile.read(path)
    except (ValueError, EOFError, OSError, IndexError, TypeError) as exc:
        raise DataFileError(f"{name} is not a readable WAV audio file ({exc})") from None
    data = np.asarray(data)
    if data.ndim == 1:
        data = data[:, None]
    if data.ndim != 2:
        raise DataFileError(f"{name}: unexpected sample array of shape {data.shape}")
    n, channels = data.shape
    if n == 0 or channels == 0:
        raise DataFileError(f"{name} is empty: no audio samples")
    if not file_rate or file_rate <= 0:
        raise DataFileError(f"{name}: invalid sample rate {file_rate}")
    file_rate = float(file_rate)
    length = n / file_rate

    if channel is not None:
        if not 0 <= channel < channels:
            raise ParameterError(
                f"channel {channel} out of range: {name} has {channels} channel"
                f"{'s' if channels > 1 else ''} (0–{channels - 1})"
            )
    t0 = 0.0 if start is None else float(start)
    t1 = length if end is None else float(end)
    if not 0 <= t0 < length:
        raise ParameterError(f"start {t0:g} s is outside {name} (0 … {length:.3f} s)")
    if t1 > length + 1.0 / file_rate or t1 <= 0:
        raise ParameterError(f"end {t1:g} s is outside {name} (0 … {length:.3f} s)")
    if t1 <= t0:
        raise ParameterError(f"end {t1:g} s must come after start {t0:g} s")
    i0, i1 = int(round(t0 * file_rate)), min(int(round(t1 * file_rate)), n)
    span = i1 - i0
    if span / file_rate < min_duration:
        what = "the selection" if (start is not None or end is not None) else name
        raise DataFileError(
            f"{what} is too short: {span / file_rate * 1e3:.1f} ms, at least "
            f"{min_duration * 1e3:.0f} ms needed"
        )
    x, clipped, notes = _normalise(data[i0:i1], name)
    if channel is None:
        used: int | str = "mean" if channels > 1 else 0
        if channels > 1:
            notes.insert(0, f"mean of the {channels} channels (choose one with --channel)")
        x = x.mean(axis=1)
        clipped = clipped.any(axis=1)
    else:
        used = channel
        x, clipped = x[:, channel], clipped[:, channel]
    share = float(np.mean(clipped))
    if share > CLIP_LIMIT:
        raise DataFileError(
            f"{name} is mostly clipped: {100 * share:.1f} % of the samples are at full scale "
            f"(more than {100 * CLIP_LIMIT:.0f} % is refused)"
        )
    if share > CLIP_NOTE:
        notes.append(f"{100 * share:.2f} % of the samples are clipped (at full scale)")
    rms = float(np.sqrt(np.mean(x * x)))
    if rms < SILENCE_RMS:
        level = "no signal at all" if rms == 0 else f"RMS {20 * np.log10(rms):.0f} dBFS"
        raise DataFileError(
            f"{name} is silent: {level} (below {20 * np.log10(SILENCE_RMS):.0f} dBFS)"
        )
    out_rate = file_rate
    if rate is not None and abs(rate - file_rate) > 1e-9 * file_rate:
        if not rate > 0:
            raise ParameterError(f"the analysis rate must be positive, got {rate:g} Hz")
        x = _resample(x, file_rate, float(rate))
        out_rate = float(rate)
        notes.append(f"resampled from {file_rate:g} Hz to {out_rate:g} Hz")
        x = np.clip(x, -1.0, 1.0)
    return Audio(
        samples=x,
        rate=out_rate,
        channel=used,
        duration=len(x) / out_rate,
        start=i0 / file_rate,
        notes=notes,
        clipped_share=share,
        path=name,
        channels=channels,
    )
