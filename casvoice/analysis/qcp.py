"""Quasi-closed-phase (QCP) analysis of the vocal tract (Airaksinen, Raitio, Story & Alku
2014, IEEE/ACM TASLP 22, 596–607).

IAIF fits the tract to every sample of a frame, the glottal excitation included; the main
excitation at each closure biases the formants and leaves ripple in the closed phase of
the recovered flow. QCP fits the tract by *weighted* linear prediction (WLP, Ma, Kamp &
Willems 1993): the prediction error e_n = Σ_k a_k x_{n−k} (a_0 = 1) is minimised in
Σ_n w_n e_n², with the weight w (the *attenuated main excitation*, AME) equal to 1 over
most of each cycle and to a small ``d`` around each closure, where the glottis drives the
tract hardest. The tract is then what rings in the (quasi-)closed phase.

AME (:func:`ame_weights`), per cycle starting at GCI t_k with period T_k: w = 1 from
t_k + PQ T_k for DQ T_k, with linear ramps of ``ramp`` samples at both ends, and ``d``
elsewhere. The paper's values: DQ = 0.7, PQ = 0.1, d = 1e-5, ramp 7 samples at 16 kHz
(scaled with the rate here). The closures come from a first IAIF pass
(:func:`casvoice.analysis.speech.speech_iaif` with ``method="qcp"``).

WLP (:func:`weighted_lpc`): the covariance form over n = p … N − 1 of the frame (no
zero-padding), on the pre-emphasised (1 − z⁻¹), Hamming-windowed frame, as in the paper.
Unlike the autocorrelation method, WLP does not guarantee a stable A(z); the inverse
filter is an FIR filter and needs none, and :func:`casvoice.analysis.iaif.lpc_formants`
reports only the poles inside the unit circle.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..errors import ParameterError

#: The AME's duration and position quotients, and its floor (Airaksinen et al. 2014).
AME_DQ, AME_PQ, AME_FLOOR = 0.7, 0.1, 1e-5


def ame_weights(n: int, gci, periods, dq: float = AME_DQ, pq: float = AME_PQ,
                floor: float = AME_FLOOR, ramp: int = 7) -> np.ndarray:
    """The AME weights of a frame of ``n`` samples (module text). ``gci``: closure
    instants in samples from the frame's start (may lie before it); ``periods``: each
    cycle's period in samples (one number for all, or one per GCI). Without a GCI the
    weights are all 1 (plain covariance LPC)."""
    if not (0 < dq and 0 <= pq and dq + pq <= 1):
        raise ParameterError(f"AME quotients need DQ > 0, PQ >= 0, DQ + PQ <= 1; got "
                             f"DQ = {dq:g}, PQ = {pq:g}")
    gci = np.atleast_1d(np.asarray(gci, dtype=float))
    if len(gci) == 0:
        return np.ones(n)
    periods = np.broadcast_to(np.asarray(periods, dtype=float), gci.shape)
    w = np.full(n, float(floor))
    up = np.linspace(floor, 1.0, ramp + 2)[1:-1]
    for g, T in zip(gci, periods):
        a, b = int(round(g + pq * T)), int(round(g + (pq + dq) * T))
        if b <= 0 or a >= n or b <= a:
            continue
        seg = np.ones(b - a)
        r = min(ramp, (b - a) // 2)
        if r:
            seg[:r], seg[len(seg) - r :] = up[:r], up[:r][::-1]
        lo, hi = max(a, 0), min(b, n)
        w[lo:hi] = seg[lo - a : hi - a]
    return w


def weighted_lpc(x, w, order: int) -> np.ndarray:
    """A(z) = 1 + Σ a_k z⁻ᵏ minimising Σ_{n=p}^{N−1} w_n (Σ_k a_k x_{n−k})² (covariance
    form; ``w`` has the length of ``x``)."""
    x = np.asarray(x, dtype=float)
    w = np.asarray(w, dtype=float)
    if order < 1 or len(x) <= 2 * order:
        raise ParameterError(f"weighted LPC of order {order} needs more than {2 * order} "
                             f"samples, got {len(x)}")
    if w.shape != x.shape:
        raise ParameterError(f"weights of shape {w.shape} for a frame of shape {x.shape}")
    X = np.stack([x[order - k : len(x) - k] for k in range(order + 1)], axis=1)
    R = X.T @ (w[order:, None] * X)
    if not R[0, 0] > 0:
        raise ParameterError("weighted LPC of a zero signal")
    # a relative 1e-12 on the diagonal keeps R positive definite on degenerate frames (the
    # normal equations of a resonant tract are ill-conditioned: more would bias A(z))
    Rp = R[1:, 1:] + 1e-12 * np.trace(R[1:, 1:]) / order * np.eye(order)
    return np.concatenate([[1.0], np.linalg.solve(Rp, -R[1:, 0])])


def qcp_tract(frame, fs: float, gci, periods, order: int, ramp_s: float = 7 / 16000,
              **ame) -> np.ndarray:
    """The QCP tract polynomial of one ``frame`` of speech pressure at ``fs`` Hz, from its
    closures ``gci`` and ``periods`` (samples, as in :func:`ame_weights`); ``ame``: dq, pq,
    floor."""
    frame = np.asarray(frame, dtype=float)
    w = ame_weights(len(frame), gci, periods, ramp=max(int(round(ramp_s * fs)), 1), **ame)
    y = signal.lfilter([1.0, -1.0], [1.0], frame) * np.hamming(len(frame))
    return weighted_lpc(y, w, order)
