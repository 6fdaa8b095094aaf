"""The target of a glottis fit: one GCI-aligned glottal pulse averaged over a steady stretch
of a recovered flow (issue 10 §3).

The stretch: among the whole pulses of :func:`casvoice.analysis.gci.glottal_instants`, the
run of ``cycles`` consecutive ones (each closure followed by the next within 1.5 periods)
whose periods vary least (coefficient of variation, plus that of the AC amplitudes). Cycle
i spans [GCI_i, GCI_{i+1}] of the flow under a running median of min(1 ms, T/10) (which
keeps the pulse's monotone edges and drops an inverse filter's undershoot at the closure
and its ripple, see :mod:`casvoice.analysis.gci`); it is sampled at ``points`` phases ψ_j = j/points by linear
interpolation, its drift removed by subtracting the line through its two ends (both are
closures, equivalent points of consecutive cycles), and normalised to span [0, 1]. The
target shape is the mean of the cycles, renormalised to [0, 1]; ``spread`` is the standard
deviation across them at each phase. F0 = 1/mean period; OQ the median of the detector's
per-cycle (GCI − GOI)/T (:mod:`casvoice.analysis.voice_quality`), so that a model's OQ,
measured by the same detector, means the same.

An uncalibrated recording fixes the pulse's shape and timing, not its scale or offset: a
fit compares shapes up to an affine map (see :mod:`casvoice.inverse.glottis_fit`).

The spectrum envelope (``harmonics_db``): the harmonic amplitudes A_k (k = 1 … K) of the
flow *itself* over the stretch (not the running median, which would smooth the closure and
lower the high harmonics), measured as :func:`casvoice.analysis.voice_quality.
harmonic_amplitudes` measures H1–H2 (a Hann window over the cycles, peaks of a zero-padded
FFT: no interpolation between samples, which would lower the harmonics near fs/2 by up to
6 dB), as levels 20 log10(A_k/A_1), dB re the fundamental. K = the harmonics below 0.45 fs
(at most 30 and points/2 − 1): above, the inverse-filtered flow holds nothing. Level 2 is
−(H1–H2) of the flow, and the levels are scale-free, as an uncalibrated recording needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataFileError, ParameterError
from .gci import BASELINE_MEDIAN_S, GlottalInstants, running_median
from .voice_quality import harmonic_amplitudes, median_oq


@dataclass
class PulseTarget:
    """A GCI-aligned mean pulse.

    phase : ψ_j = j/points, j = 0 … points − 1 (phase 0 = the closure)
    shape : the mean normalised pulse there (0 … 1); spread : its across-cycle standard
        deviation (same units)
    f0_hz : 1/mean period; period_cv : the periods' coefficient of variation
    oq : the median detector open quotient of the cycles (None if no cycle has one)
    gci_s : the closures of the stretch (cycles + 1 of them; s, from the signal's start)
    cycles : the number averaged
    harmonics_db : levels of harmonics 1 … K re the first (dB; the first is 0), module text
    """

    phase: np.ndarray
    shape: np.ndarray
    spread: np.ndarray
    f0_hz: float
    period_cv: float
    oq: float | None
    gci_s: np.ndarray
    cycles: int
    harmonics_db: np.ndarray | None = None

    def to_dict(self) -> dict:
        return {
            "f0_hz": self.f0_hz,
            "oq": self.oq,
            "cycles": self.cycles,
            "period_cv": self.period_cv,
            "start_s": float(self.gci_s[0]),
            "end_s": float(self.gci_s[-1]),
            "harmonics_db": None if self.harmonics_db is None else self.harmonics_db.tolist(),
        }


def _consecutive(g: GlottalInstants) -> np.ndarray:
    """For each whole pulse i, True when pulse i + 1 follows it directly (its closure is the
    next closure detected, within 1.5 periods)."""
    if len(g) < 2:
        return np.zeros(len(g), bool)
    gap = np.diff(g.gci_s)
    nxt = np.searchsorted(g.all_gci_s, g.gci_s[:-1], side="right")
    direct = np.isclose(g.all_gci_s[np.minimum(nxt, len(g.all_gci_s) - 1)], g.gci_s[1:])
    return np.r_[direct & (gap < 1.5 * g.period_s[:-1]), False]


def pulse_target(flow, fs: float, instants: GlottalInstants, cycles: int = 8,
                 points: int = 100) -> PulseTarget:
    """The mean pulse of the steadiest ``cycles`` consecutive cycles of ``flow`` (sampled at
    ``fs`` Hz) with its closures and openings ``instants`` (see the module text).

    Raises :class:`DataFileError` when fewer than ``cycles`` consecutive whole cycles exist
    (too short or too irregular a voiced stretch: lower ``cycles`` or choose another span).
    """
    if cycles < 1 or points < 16:
        raise ParameterError(f"need cycles >= 1 and points >= 16, got {cycles}, {points}")
    flow = np.asarray(flow, float)
    ok = _consecutive(instants)
    # windows of `cycles` cycles need cycles + 1 closures, the first `cycles` linked
    runs = np.convolve(ok.astype(int), np.ones(cycles, int), "valid") == cycles
    starts = np.flatnonzero(runs)
    if len(starts) == 0:
        longest = _longest_run(ok)
        raise DataFileError(
            f"no {cycles} consecutive glottal cycles found (the longest regular stretch has "
            f"{longest}): the voiced part is too short or too irregular. Lower --cycles or "
            "pick a steadier span with --start/--end"
        )
    T = np.diff(instants.gci_s)
    amp = instants.f_ac

    def score(i):
        t, a = T[i : i + cycles], amp[i : i + cycles]
        return np.std(t) / np.mean(t) + np.std(a) / np.mean(a)

    i0 = int(min(starts, key=score))
    gci = instants.gci_s[i0 : i0 + cycles + 1]
    phase = np.arange(points) / points
    tt = np.arange(len(flow)) / fs

    def cycles_of(f):
        """Each cycle of ``f`` on the phases, its drift (the line through its ends) removed."""
        out = []
        for a, b in zip(gci[:-1], gci[1:]):
            u = np.interp(a + np.r_[phase, 1.0] * (b - a), tt, f)
            out.append((u - (u[0] + np.r_[phase, 1.0] * (u[-1] - u[0])))[:-1])
        return np.array(out)

    f0 = 1.0 / np.mean(np.diff(gci))
    K = int(min(30, points // 2 - 1, np.floor(0.45 * fs / f0)))
    seg = flow[int(np.floor(gci[0] * fs)) : int(np.ceil(gci[-1] * fs)) + 1]
    A = harmonic_amplitudes(seg, fs, f0, K, periods=cycles)
    harmonics = 20 * np.log10(A / A[0])
    smooth = running_median(flow, fs, min(BASELINE_MEDIAN_S, 0.1 * np.mean(np.diff(gci))))
    R = cycles_of(smooth)
    R = (R - R.min(axis=1, keepdims=True)) / np.ptp(R, axis=1, keepdims=True)
    mean = R.mean(axis=0)
    lo, hi = mean.min(), mean.max()
    # the pulse of cycle [GCI_i, GCI_i+1] is the one that closes at GCI_i+1
    oq = median_oq(instants, slice(i0 + 1, i0 + cycles + 1))
    periods = np.diff(gci)
    return PulseTarget(
        phase=phase,
        shape=(mean - lo) / (hi - lo),
        spread=R.std(axis=0) / (hi - lo),
        f0_hz=float(1.0 / periods.mean()),
        period_cv=float(periods.std() / periods.mean()),
        oq=oq,
        gci_s=gci,
        cycles=cycles,
        harmonics_db=harmonics,
    )


def _longest_run(ok) -> int:
    best = cur = 0
    for v in ok:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best
