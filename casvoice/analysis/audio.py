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

The file layer (:func:`wav_header`): the RIFF chunks are walked before SciPy decodes the
samples, so that a header cut short, a fmt chunk with no channels or no sample rate, or a
missing data chunk is refused by name (:class:`DataFileError`), and two kinds of damaged
size fields are read as Praat and sox read them:

* placeholders — a recorder that streams to disk writes the RIFF and data sizes before it
  knows them (e.g. RIFF 8 and data 0xFFFFFFD4 in Praat's ``cl_F1_2b_egg.wav``, or 0 or
  0xFFFFFFFF) and never comes back: the data run to the end of the file;
* a cut — the sizes agree with each other but the file ends inside the data chunk (an
  interrupted copy or download): the whole sample frames present are read.

Either way a note says so. Any other failure of the reader on the file's bytes is a
:class:`DataFileError` naming the file; no exception of the file layer reaches a user.

Rates (:func:`max_analysis_rate`): the analysis rate is at most twice the file's rate or
20 kHz, whichever is higher, and never above :data:`MAX_RATE` (192 kHz, the highest rate
of audio interfaces): resampling higher adds no information, only samples (0.5 s at 1 GHz
would be a 4 GB array).
"""

from __future__ import annotations

import io
import math
import os
import struct
import warnings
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
#: Highest analysis rate (Hz): the highest rate audio interfaces record at.
MAX_RATE = 192000.0
#: Data sizes a streaming recorder leaves in the header (besides sizes past the file's end).
_PLACEHOLDER_SIZES = (0, 0xFFFFFFFF)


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
    band_hz: float = math.inf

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
    if ratio == 0 or abs(float(ratio) * rate_in - rate_out) > 1e-6 * rate_out:
        raise ParameterError(f"cannot resample {rate_in:g} Hz to {rate_out:g} Hz exactly")
    return signal.resample_poly(x, ratio.numerator, ratio.denominator)


def max_analysis_rate(file_rate: float) -> float:
    """The highest analysis rate (Hz) for a file recorded at ``file_rate`` Hz (module text):
    2 × max(file_rate, 10 kHz), at most :data:`MAX_RATE`."""
    return min(2.0 * max(float(file_rate), 10000.0), MAX_RATE)


@dataclass
class WavHeader:
    """What the chunks of a RIFF/RIFX WAV file say (:func:`wav_header`).

    rate: Hz; channels; block_align: bytes per sample frame; bits: bits per sample;
    data_offset: first byte of the samples; data_bytes: the bytes of whole sample frames
    that are there to read; declared_bytes: what the data chunk's size field says;
    file_bytes: the file's size; repaired: the size fields had to be corrected (a
    placeholder or a cut, see the module text) for the samples to be read; notes: what was
    found. ``None`` fields for an RF64 file, left to SciPy."""

    rate: int
    channels: int
    block_align: int | None = None
    bits: int | None = None
    data_offset: int | None = None
    data_bytes: int | None = None
    declared_bytes: int | None = None
    file_bytes: int = 0
    big_endian: bool = False
    repaired: bool = False
    notes: list[str] = field(default_factory=list)


def _bad(name: str, why: str) -> DataFileError:
    return DataFileError(f"{name} is not a readable WAV audio file ({why})")


def wav_header(path) -> WavHeader:
    """Walk the chunks of the WAV file ``path`` (module text) and return its
    :class:`WavHeader`. Raises :class:`DataFileError` naming the file for anything that is
    not a WAV header with a fmt chunk (channels, rate and block size all non-zero) before a
    data chunk."""
    path = Path(path)
    name = str(path)
    if not path.exists():
        raise DataFileError(f"{name}: no such file")
    if path.is_dir():
        raise DataFileError(f"{name} is a folder, not a WAV file")
    if not path.is_file():  # a pipe would block the read, a device never end it
        raise DataFileError(f"{name} is not a regular file (a device or a pipe), not a WAV file")
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            return _walk_chunks(f, size, name)
    except OSError as exc:
        raise DataFileError(f"{name} cannot be read ({exc.strerror or exc})") from None


def _walk_chunks(f, size: int, name: str) -> WavHeader:
    head = f.read(12)
    if len(head) < 12:
        raise _bad(name, f"{size} bytes: shorter than the 12-byte RIFF header")
    magic, form = head[:4], head[8:12]
    if magic == b"RF64" and form == b"WAVE":
        # 64-bit sizes live in a ds64 chunk: SciPy reads those itself
        return WavHeader(rate=0, channels=0, file_bytes=size)
    if magic not in (b"RIFF", b"RIFX") or form != b"WAVE":
        raise _bad(name, f"it starts with {head[:4]!r}…{form!r}, not RIFF…WAVE")
    end = ">" if magic == b"RIFX" else "<"
    riff_size = struct.unpack(end + "I", head[4:8])[0]
    fmt = None
    pos = 12
    while True:
        f.seek(pos)
        chunk = f.read(8)
        if len(chunk) < 8:
            what = "the fmt chunk" if fmt is None else "the data chunk"
            raise _bad(name, f"the file ends at byte {size} before {what}")
        cid, csize = chunk[:4], struct.unpack(end + "I", chunk[4:])[0]
        if cid == b"fmt ":
            body = f.read(min(csize, 16))
            if csize < 16 or len(body) < 16:
                raise _bad(
                    name, f"the fmt chunk at byte {pos} is cut short: {len(body)} of its 16 bytes"
                )
            _tag, channels, rate, _bps, block_align, bits = struct.unpack(end + "HHIIHH", body)
            if channels == 0:
                raise _bad(name, "its fmt chunk declares 0 channels")
            if rate == 0:
                raise _bad(name, "its fmt chunk declares a sample rate of 0 Hz")
            if block_align < channels:
                raise _bad(
                    name,
                    f"its fmt chunk declares {block_align} bytes per sample "
                    f"frame for {channels} channels: less than one per sample",
                )
            fmt = (channels, rate, block_align, bits)
        elif cid == b"data":
            if fmt is None:
                raise _bad(name, "the data chunk comes before any fmt chunk")
            break
        pos += 8 + csize + (csize & 1)
        if pos > size:
            raise _bad(
                name,
                f"the chunk {cid!r} runs to byte {pos}, past the end of the file at byte "
                f"{size}, and no data chunk was found",
            )
    channels, rate, block_align, bits = fmt
    offset = pos + 8
    available = size - offset
    notes: list[str] = []
    repaired = False
    declared = csize
    if csize > available or (csize in _PLACEHOLDER_SIZES and riff_size + 8 < size):
        # the data chunk claims bytes the file does not hold, or a streaming recorder's
        # placeholder: keep every whole sample frame up to the end of the file
        placeholder = (
            csize in _PLACEHOLDER_SIZES
            or riff_size in _PLACEHOLDER_SIZES
            or riff_size + 8 < offset + csize
        )
        nbytes = available - available % block_align
        frames = nbytes // block_align
        if placeholder:
            notes.append(
                f"the header's sizes are placeholders (RIFF {riff_size:#010x}, data "
                f"{csize:#010x}, as a streaming recorder leaves them): the data were read to "
                f"the end of the file, {frames} sample frames, as Praat and sox read them"
            )
        else:
            notes.append(
                f"the file is cut short: its data chunk holds {available} of the {csize} "
                f"bytes its header declares ({100 * available / csize:.0f} %); the "
                f"{frames} whole sample frames present were read"
            )
        csize, repaired = nbytes, True
    elif csize % block_align:
        tail = csize % block_align
        notes.append(
            f"the data chunk ends inside a sample frame: its last {tail} bytes were dropped"
        )
        csize, repaired = csize - tail, True
    elif riff_size + 8 < offset + csize:
        repaired = True  # a RIFF size that ends before the data: SciPy would stop there
    return WavHeader(
        rate=rate,
        channels=channels,
        block_align=block_align,
        bits=bits,
        data_offset=offset,
        data_bytes=csize,
        declared_bytes=declared,
        file_bytes=size,
        big_endian=end == ">",
        repaired=repaired,
        notes=notes,
    )


def _read_samples(path: Path, header: WavHeader) -> tuple[int, np.ndarray, list[str]]:
    """(rate, samples, notes) of the WAV file ``path`` by SciPy, its sizes corrected first
    if ``header`` says so; any failure is a :class:`DataFileError` naming the file."""
    from scipy.io import wavfile

    name = str(path)
    source: object = path
    if header.repaired:
        # SciPy trusts the size fields: give it the file with the true ones
        with open(path, "rb") as f:
            buf = bytearray(f.read(header.data_offset + header.data_bytes))
        u32 = ">I" if header.big_endian else "<I"
        struct.pack_into(u32, buf, 4, min(len(buf) - 8, 0xFFFFFFFF))
        struct.pack_into(u32, buf, header.data_offset - 4, header.data_bytes)
        source = io.BytesIO(bytes(buf))
    notes: list[str] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", wavfile.WavFileWarning)
            file_rate, data = wavfile.read(source)
    except Exception as exc:  # a parser of untrusted bytes: any failure is the file's
        # (struct.error, ZeroDivisionError, UnboundLocalError, TypeError, … were seen)
        raise _bad(name, f"{type(exc).__name__}: {exc}") from None
    for w in caught:
        msg = str(w.message)
        if issubclass(w.category, wavfile.WavFileWarning) and "not understood" not in msg:
            notes.append(f"the WAV reader says: {msg}")  # unknown (metadata) chunks: skipped
    return file_rate, data, notes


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
    rate : the rate to resample to (Hz, ``scipy.signal.resample_poly``); default the file's;
        at most :func:`max_analysis_rate` of the file's
    min_duration : shortest span accepted (s)

    Raises :class:`DataFileError` for a file that is missing, not a WAV file (any failure
    of the file layer, module text), empty, shorter than ``min_duration``, silent or mostly
    clipped (the share is given), and :class:`ParameterError` for a channel out of range, a
    span outside the file or not finite, or an analysis rate not finite or above the limit.
    """
    path = Path(path)
    name = str(path)
    for what, v in (("start", start), ("end", end), ("the analysis rate", rate)):
        if v is not None and not math.isfinite(v):
            raise ParameterError(f"{what} must be a finite number, got {v}")
    header = wav_header(path)
    if rate is not None and header.rate and rate > max_analysis_rate(header.rate):
        raise ParameterError(
            f"the analysis rate {rate:g} Hz is above {max_analysis_rate(header.rate):g} Hz, "
            f"the limit for {name} at {header.rate} Hz (twice its rate or 20 kHz, at most "
            f"{MAX_RATE:g} Hz: resampling higher adds no information)"
        )
    file_rate, data, reader_notes = _read_samples(path, header)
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
    notes = header.notes + reader_notes + notes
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
        if rate > max_analysis_rate(file_rate):  # RF64: the rate is known only now
            raise ParameterError(
                f"the analysis rate {rate:g} Hz is above {max_analysis_rate(file_rate):g} Hz, "
                f"the limit for {name} at {file_rate:g} Hz"
            )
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
        band_hz=min(file_rate, out_rate) / 2,
    )
