"""Voicing and F0 per frame of recorded speech (issue 10 §2).

Voicing and F0 (:func:`voicing`): the YIN method (de Cheveigné & Kawahara 2002, JASA 111,
1917) on frames of ``frame_s`` (40 ms) every ``hop_s`` (10 ms). Per frame, after removing
its mean, the difference function d(τ) = Σ_j (x_j − x_{j+τ})² over the first
``frame − τ_max`` samples (computed by FFT), its cumulative-mean normalisation
d'(τ) = d(τ) τ / Σ_{k≤τ} d(k), and the period is the first local minimum of d' below
``threshold`` (0.15) in the lag range of [fmin, fmax] (60–500 Hz), else the global minimum
there; the lag is refined by a parabola through the three samples around it. Choosing the
*first* dip (not the deepest) avoids the octave-down errors of autocorrelation maxima. A
frame is voiced when d' at its period is below ``voicing_threshold`` (0.35; d' ≈ 1 − the
normalised periodicity) and its RMS is within ``energy_floor_db`` (35 dB) of the loudest
frame's. F0 of the recording: the median over the voiced frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataFileError, ParameterError


@dataclass
class Voicing:
    """Per-frame voicing: t_s frame centres (s, from the first sample); f0_hz (NaN where
    unvoiced); voiced (bool); aperiodicity (YIN's d' at the period, 0 = periodic);
    level_db (frame RMS re the loudest frame); frame_s, hop_s (s)."""

    t_s: np.ndarray
    f0_hz: np.ndarray
    voiced: np.ndarray
    aperiodicity: np.ndarray
    level_db: np.ndarray
    frame_s: float
    hop_s: float

    @property
    def f0_median_hz(self) -> float:
        """Median F0 over the voiced frames (NaN if none)."""
        return float(np.median(self.f0_hz[self.voiced])) if self.voiced.any() else float("nan")

    def frames(self) -> list[dict]:
        """``[{"t_s", "voiced", "f0_hz"}]`` per frame (f0_hz ``None`` where unvoiced)."""
        return [
            {"t_s": float(t), "voiced": bool(v), "f0_hz": float(f) if v else None}
            for t, v, f in zip(self.t_s, self.voiced, self.f0_hz)
        ]


def frame_starts(n: int, frame: int, hop: int) -> np.ndarray:
    """First samples of the frames of ``frame`` samples every ``hop`` that fit in ``n``."""
    if n < frame:
        return np.array([], dtype=int)
    return np.arange(0, n - frame + 1, hop)


def voicing(
    x,
    fs: float,
    fmin: float = 60.0,
    fmax: float = 500.0,
    frame_s: float = 0.04,
    hop_s: float = 0.01,
    threshold: float = 0.15,
    voicing_threshold: float = 0.35,
    energy_floor_db: float = 35.0,
) -> Voicing:
    """Voicing and F0 per frame of ``x`` sampled at ``fs`` Hz (YIN, see the module text)."""
    x = np.asarray(x, dtype=float)
    if not 0 < fmin < fmax < fs / 2:
        raise ParameterError(f"F0 range needs 0 < fmin < fmax < fs/2, got {fmin:g}–{fmax:g} Hz")
    frame, hop = int(round(frame_s * fs)), max(int(round(hop_s * fs)), 1)
    tau_min, tau_max = max(int(np.floor(fs / fmax)), 2), int(np.ceil(fs / fmin))
    width = frame - tau_max - 1
    if width < tau_max // 2 or width < 8:
        raise ParameterError(
            f"a {frame_s * 1e3:g} ms frame is too short for fmin = {fmin:g} Hz: "
            f"use frames of at least {1.5 * tau_max / fs * 1e3:.0f} ms"
        )
    starts = frame_starts(len(x), frame, hop)
    if len(starts) == 0:
        raise DataFileError(f"too short for one {frame_s * 1e3:g} ms voicing frame")
    frames = np.stack([x[s : s + frame] for s in starts])
    frames = frames - frames.mean(axis=1, keepdims=True)
    rms = np.sqrt(np.mean(frames**2, axis=1))
    with np.errstate(divide="ignore"):
        level = 20 * np.log10(rms / max(rms.max(), 1e-300))

    # d(τ) = e(0) + e(τ) − 2 r(τ), e(τ) = Σ_{j<W} x_{j+τ}², r(τ) = Σ_{j<W} x_j x_{j+τ}
    nfft = 1 << int(np.ceil(np.log2(frame + width)))
    head = np.fft.rfft(frames[:, :width], nfft)
    full = np.fft.rfft(frames, nfft)
    r = np.fft.irfft(np.conj(head) * full, nfft)[:, : tau_max + 2]
    c = np.concatenate([np.zeros((len(frames), 1)), np.cumsum(frames**2, axis=1)], axis=1)
    lags = np.arange(tau_max + 2)
    e = c[:, lags + width] - c[:, lags]
    d = np.maximum(e[:, :1] + e - 2 * r, 0.0)
    cum = np.cumsum(d[:, 1:], axis=1)
    dn = np.ones_like(d)
    with np.errstate(invalid="ignore", divide="ignore"):
        dn[:, 1:] = np.where(cum > 0, d[:, 1:] * lags[1:] / cum, 1.0)

    f0 = np.full(len(frames), np.nan)
    aper = np.ones(len(frames))
    for i, row in enumerate(dn):
        seg = row[tau_min : tau_max + 1]
        interior = (seg[1:-1] <= seg[:-2]) & (seg[1:-1] <= seg[2:])
        dips = np.flatnonzero(interior & (seg[1:-1] < threshold)) + 1
        k = int(dips[0]) if len(dips) else int(np.argmin(seg))
        tau = tau_min + k
        if tau <= tau_min or tau >= tau_max:  # the edge of the range: no period within it
            aper[i] = float(row[tau])
            continue
        a, b, cc = row[tau - 1], row[tau], row[tau + 1]
        den = a - 2 * b + cc
        shift = 0.5 * (a - cc) / den if den > 0 else 0.0
        aper[i] = float(b - 0.25 * (a - cc) * shift)
        f0[i] = fs / (tau + float(np.clip(shift, -0.5, 0.5)))
    voiced = np.isfinite(f0) & (aper < voicing_threshold) & (level > -energy_floor_db)
    t = (starts + frame / 2) / fs
    return Voicing(t, f0, voiced, aper, level, frame / fs, hop / fs)
