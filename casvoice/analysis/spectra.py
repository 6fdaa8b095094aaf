"""Spectra and audio of simulated signals (scipy.signal, scipy.io.wavfile).

The thesis scheme's time grid is not uniform (shortened switching steps), so signals are
first interpolated linearly onto the uniform grid of the nominal step.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..errors import ParameterError


def uniform(t, y, dt: float, start: float | None = None):
    """(t_u, y_u): ``y`` interpolated onto a uniform grid of step ``dt`` from ``start``."""
    t = np.asarray(t)
    t0 = t[0] if start is None else start
    tu = np.arange(t0, t[-1], dt)
    return tu, np.interp(tu, t, y)


def periodogram(x, fs: float, window: str = "hann"):
    """``(f (Hz), P)``: the one-sided power spectrum of ``x`` (its mean removed) sampled at
    ``fs`` Hz under ``window`` ("hann", periodic, or "boxcar"; any other name of
    ``scipy.signal.get_window``): ``scipy.signal.periodogram(x, fs, window,
    scaling="spectrum")`` to rounding (tests/test_spectra.py), on NumPy's FFT alone. Why
    not SciPy's: importing scipy.signal costs a sweep's worker 0.8–1.3 s before its first
    point, and every map point is such a worker's."""
    x = np.asarray(x, float)
    n = len(x)
    if window == "hann":  # periodic ("fftbins"), as scipy.signal.get_window gives it
        w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / n)
    elif window == "boxcar":
        w = np.ones(n)
    else:
        from scipy import signal  # only here: see above

        w = signal.get_window(window, n)
    X = np.fft.rfft(w * (x - np.mean(x)))
    P = np.abs(X) ** 2 / np.sum(w) ** 2
    P[1 : n // 2 + (n % 2)] *= 2  # one-sided: every bin but DC and (n even) Nyquist twice
    return np.fft.rfftfreq(n, 1.0 / fs), P


def spectrum(t, y, dt: float, skip: float = 0.0, window: str = "hann"):
    """Power spectrum of y(t) after ``skip`` seconds: ``(f (Hz), level (dB re max))``."""
    tu, yu = uniform(t, y, dt, start=t[0] + skip)
    if len(yu) < 16:
        raise ParameterError(f"too short a signal for a spectrum after skipping {skip} s")
    f, P = periodogram(yu - np.mean(yu), 1.0 / dt, window)
    with np.errstate(divide="ignore"):
        level = 10 * np.log10(P / np.max(P))
    return f, level


def harmonic_levels(f, level, f0: float, count: int):
    """Spectrum level (dB) at the harmonics k f0, k = 1 … count (peak within ±f0/4) of a
    :func:`spectrum` ``(f, level)``: dB re the spectrum's maximum, not re H1 (for a segment's
    amplitudes see :func:`casvoice.analysis.voice_quality.harmonic_amplitudes`)."""
    out = []
    for k in range(1, count + 1):
        sel = np.abs(f - k * f0) <= f0 / 4
        out.append(float(np.max(level[sel])) if sel.any() else np.nan)
    return np.array(out)


def write_wav(path, t, y, dt: float, rate: int = 44100, skip: float = 0.0) -> Path:
    """Write y(t) as 16-bit WAV at ``rate`` Hz, each channel normalised to 0.9 of full
    scale: ``y`` one signal (mono) or a list of signals on the same times (one channel
    each, in order).

    Resampled with ``scipy.signal.resample_poly`` (polyphase, anti-aliased); written to a
    temporary file and renamed, so nothing half-written is left behind.
    """
    path = Path(path)
    if path.suffix.lower() != ".wav":
        raise ParameterError(f"--wav must name a .wav file, got {path}")
    signals = [y] if np.ndim(y) == 1 else list(y)
    ratio = Fraction(rate * dt).limit_denominator(2000)
    channels = []
    for one in signals:
        tu, yu = uniform(t, one, dt, start=t[0] + skip)
        from scipy import signal  # its import is a second: only when audio is written

        audio = signal.resample_poly(yu - np.mean(yu), ratio.numerator, ratio.denominator)
        peak = np.max(np.abs(audio))
        channels.append(np.zeros_like(audio) if peak == 0 else 0.9 * audio / peak)
    pcm = np.round(np.column_stack(channels) * 32767).astype(np.int16)
    pcm = pcm[:, 0] if len(channels) == 1 else pcm
    from scipy.io import wavfile  # on demand: scipy.io costs ~70 ms of every sweep worker's start

    return atomic_write(path, lambda tmp: wavfile.write(tmp, rate, pcm), suffix=".wav.part")
