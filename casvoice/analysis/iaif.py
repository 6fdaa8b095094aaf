"""Iterative adaptive inverse filtering (IAIF, Alku 1992; spec §7) and the LPC pieces it uses.

IAIF estimates the vocal-tract filter by iterated all-pole (LPC) fits, the glottal
contribution being removed first by a low-order fit, and inverse filters the signal to
recover the glottal flow. A first-order lip-radiation model (1 − d z⁻¹) is cancelled by the
leaky integrator 1/(1 − d z⁻¹), or for d = 1 by exact integration with the drift removed at
zero phase (:func:`integrate`). LPC is the autocorrelation method
(``scipy.linalg.solve_toeplitz``); filtering is ``scipy.signal.lfilter``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.linalg import solve_toeplitz

from ..errors import ParameterError
from .spectra import uniform


def lpc(x, order: int, window: str = "hann") -> np.ndarray:
    """All-pole coefficients ``a`` (``a[0] = 1``) of order ``order`` by the autocorrelation
    method on the windowed signal: x[n] ≈ −Σ a[k] x[n−k]."""
    x = np.asarray(x, dtype=float)
    if order < 1 or len(x) <= order:
        raise ParameterError(f"LPC order {order} needs 1 <= order < {len(x)} samples")
    xw = x * signal.get_window(window, len(x))
    r = signal.correlate(xw, xw, mode="full", method="fft")[len(x) - 1 : len(x) + order]
    if r[0] <= 0:
        raise ParameterError("LPC of a zero signal")
    r[0] *= 1 + 1e-9  # white-noise correction: keeps the Toeplitz system positive definite
    return np.concatenate([[1.0], solve_toeplitz(r[:order], -r[1 : order + 1])])


def lpc_formants(a, fs: float, fmin: float = 90.0, max_bandwidth: float = 600.0):
    """Formant frequencies and bandwidths (Hz) from the roots of A(z), sorted by frequency:
    the poles in the upper half plane with frequency ≥ ``fmin`` and bandwidth
    −(fs/π) ln|z| ≤ ``max_bandwidth``."""
    z = np.roots(a)
    z = z[np.imag(z) > 0]
    f = np.angle(z) * fs / (2 * np.pi)
    b = -np.log(np.abs(z)) * fs / np.pi
    keep = (f >= fmin) & (b > 0) & (b <= max_bandwidth)  # b <= 0: a pole on or outside |z| = 1
    order = np.argsort(f[keep])
    return f[keep][order], b[keep][order]


def integrate(dg, lip: float | None, fs: float, highpass_hz: float = 40.0) -> np.ndarray:
    """Undo a lip radiation (1 − d z⁻¹) on the inverse-filtered ``dg``.

    lip = d < 1 : the leaky integrator 1/(1 − d z⁻¹), causal, the convention of IAIF. It is
        a first-order high-pass of the flow (corner fs (1 − d)/2π, 25 Hz at d = 0.99 and
        16 kHz): across a closed phase the flow then relaxes toward zero, and the closed
        phase slopes — by 6 of a 30-unit pulse on the model's own radiated pressure, which
        puts the detector's opening early (OQ 0.99 measured, 0.69 true).
    lip = 1 : exact integration (a cumulative sum), then the drift removed by a zero-phase
        2nd-order Butterworth high-pass at ``highpass_hz``; zero phase keeps a flat closed
        phase flat. The speech was high-passed at the same corner before the inverse filter,
        so the flow has nothing below it to lose.
    lip = None : ``dg`` is a flow already; returned as it is.
    """
    if lip is None:
        return np.asarray(dg, dtype=float)
    if not 0 < lip <= 1:
        raise ParameterError(f"the lip-radiation coefficient must lie in (0, 1], got {lip:g}")
    if lip < 1:
        return signal.lfilter([1.0], [1.0, -lip], dg)
    if not highpass_hz > 0:
        raise ParameterError("exact integration (lip = 1) needs a high-pass corner "
                             "highpass_hz > 0 to remove the drift")
    sos = signal.butter(2, highpass_hz, "high", fs=fs, output="sos")
    return signal.sosfiltfilt(sos, np.cumsum(dg))


#: The shortest signal IAIF takes (samples).
MIN_SAMPLES = 64


def _signal(x, fs) -> np.ndarray:
    """``x`` as a float vector for IAIF, or :class:`ParameterError`: a sample rate ``fs``
    (Hz) positive and finite, at least :data:`MIN_SAMPLES` samples, all finite, not
    constant (no signal to analyse)."""
    if isinstance(fs, bool) or not isinstance(fs, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(fs) and fs > 0):
        raise ParameterError(f"the sample rate fs = {fs!r} Hz must be a positive number")
    try:
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"IAIF takes a signal of numbers, got {type(x).__name__}") from None
    if x.ndim != 1:
        raise ParameterError(f"IAIF takes one channel (a vector of samples), got shape {x.shape}")
    if len(x) < MIN_SAMPLES:
        raise ParameterError(f"IAIF needs a longer signal: at least {MIN_SAMPLES} samples, "
                             f"got {len(x)} ({len(x) / fs:.3g} s at {fs:g} Hz)")
    bad = ~np.isfinite(x)
    if bad.any():
        raise ParameterError(
            f"the signal has {int(bad.sum())} non-finite samples (NaN or inf) of {len(x)}, the "
            f"first at sample {int(np.argmax(bad))} ({np.argmax(bad) / fs:.4g} s): IAIF needs "
            "finite samples; cut or repair them"
        )
    if x.max() == x.min():
        raise ParameterError(f"the signal is constant ({x[0]:g} over all {len(x)} samples): "
                             "there is no voice to inverse filter")
    return x


@dataclass
class IAIFResult:
    """flow: the recovered glottal flow (arbitrary scale and offset); flow_derivative: its
    differences (one sample step); vocal_tract: the final LPC polynomial of the tract;
    formants_hz, bandwidths_hz: its resonances; fs: sample rate (Hz)."""

    flow: np.ndarray
    flow_derivative: np.ndarray
    vocal_tract: np.ndarray
    formants_hz: np.ndarray
    bandwidths_hz: np.ndarray
    fs: float


def iaif(x, fs: float, vt_order: int | None = None, glottis_order: int | None = None,
         lip: float | None = 0.97, highpass_hz: float = 40.0) -> IAIFResult:
    """IAIF of the pressure ``x`` sampled at ``fs`` (Hz); returns an :class:`IAIFResult`.

    vt_order : LPC order of the tract (default 2 round(fs/2000) + 4)
    glottis_order : LPC order of the glottal contribution in the second pass (default
        2 round(fs/4000))
    lip : lip-radiation coefficient d of (1 − d z⁻¹), cancelled by integration (see
        :func:`integrate`; d = 1 integrates exactly); ``None`` when ``x`` is proportional to
        the flow already (no radiation to undo)
    highpass_hz : a zero-phase high-pass (4th-order Butterworth, forward and backward)
        first removes drift below this frequency
    """
    x = _signal(x, fs)
    vt = vt_order or 2 * round(fs / 2000) + 4
    gl = glottis_order or max(2 * round(fs / 4000), 1)
    for name, order in (("vt_order", vt), ("glottis_order", gl)):
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
            raise ParameterError(f"{name} = {order!r} must be a positive whole LPC order")
    if len(x) < 4 * vt:
        raise ParameterError(
            f"IAIF of {len(x)} samples cannot fit a tract of LPC order {vt}: give at least "
            f"{4 * vt} samples ({4 * vt / fs:.3g} s at {fs:g} Hz), or a lower vt_order"
        )
    if highpass_hz and not (isinstance(highpass_hz, (int, float, np.integer, np.floating))
                            and 0 < highpass_hz < fs / 2):
        raise ParameterError(f"highpass_hz = {highpass_hz!r} Hz must lie in (0, fs/2 = "
                             f"{fs / 2:g} Hz), or be 0 for no high-pass")
    if highpass_hz:
        x = signal.sosfiltfilt(signal.butter(4, highpass_hz, "high", fs=fs, output="sos"), x)

    def leaky(y):
        # the passes integrate leakily even for lip = 1: a frame's drift would enter the fits
        return y if lip is None else signal.lfilter([1.0], [1.0, -min(lip, 0.99)], y)

    # 1st pass: a one-pole glottal tilt, then the tract, then the glottal flow
    y = signal.lfilter(lpc(x, 1), [1.0], x)
    a_vt = lpc(y, vt)
    g = leaky(signal.lfilter(a_vt, [1.0], x))
    # 2nd pass: the glottal contribution of order gl, removed; the tract again
    y = leaky(signal.lfilter(lpc(g, gl), [1.0], x))
    a_vt = lpc(y, vt)
    dg = signal.lfilter(a_vt, [1.0], x)
    flow = integrate(dg, lip, fs, highpass_hz)
    f, b = lpc_formants(a_vt, fs)
    return IAIFResult(flow, np.diff(flow, prepend=flow[0]), a_vt, f, b, fs)


def flow_agreement(recovered, model, fs: float, max_lag: float = 2e-3,
                   highpass_hz: float = 30.0) -> dict:
    """How well a recovered flow matches the model's: both high-passed at ``highpass_hz``
    (zero phase; the recovered flow has an arbitrary offset and drift), then the largest
    correlation over delays of the recovered flow in [0, ``max_lag``] s.

    The delay is physical: inverse filtering removes the tract's resonances, not the sound's
    travel time from glottis to mouth (≈ 0.5 ms through 17 cm). Returns ``{"correlation",
    "lag_s", "correlation_at_zero_lag", "high_passed": (recovered, model)}``.
    """
    sos = signal.butter(2, highpass_hz, "high", fs=fs, output="sos")
    a, b = signal.sosfiltfilt(sos, recovered), signal.sosfiltfilt(sos, model)
    # drop the filters' start-up at both ends
    edge = int(0.03 * fs)
    a, b = a[edge:-edge], b[edge:-edge]
    lags = range(0, int(round(max_lag * fs)) + 1)
    corr = [np.corrcoef(a[k:], b[: len(b) - k])[0, 1] for k in lags]
    k = int(np.argmax(corr))
    return {"correlation": float(corr[k]), "lag_s": k / fs,
            "correlation_at_zero_lag": float(corr[0]), "high_passed": (a, b)}


def simulation_iaif(sim, fs: float = 10000.0, source: str = "mouth", skip: float | None = None,
                    **options):
    """IAIF of a coupled simulation (spec §7, thesis Table 4.1 and Fig. 4.2).

    source : ``"mouth"`` (default) — the mouth pressure μ_{N+1} itself, which the resistive
        mouth condition makes proportional to the mouth flow: no radiation to cancel
        (``lip=None``). ``"radiated"`` — the time derivative of the mouth volume flow, the
        far-field radiated pressure up to a constant, whose lip radiation is cancelled
        (``lip`` 0.97 unless given, spec §7). Cancelling a lip radiation on the mouth
        pressure itself would integrate a flow-like signal once too often (measured flow
        correlation 0.06 on feedforward/oe, against 0.96 without).
    Signals after ``skip`` (default half the run) are resampled to ``fs`` with
    ``scipy.signal.resample_poly``. Returns ``(result, t, model_flow)``: the
    :class:`IAIFResult` and the model's glottal flow A_o v_o (m³/s) on the same samples.
    """
    if source not in ("radiated", "mouth"):
        raise ParameterError(f"source must be 'radiated' or 'mouth', got {source!r}")
    ratio = 1.0 / (sim.dt * fs)
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ParameterError(f"fs = {fs:g} Hz must divide the simulation rate "
                             f"1/dt = {1 / sim.dt:g} Hz")
    start = sim.t[0] + (0.5 * (sim.t[-1] - sim.t[0]) if skip is None else skip)
    tu, ug = uniform(sim.t, sim.flow, sim.dt, start=start)
    _, x = uniform(sim.t, sim.p_mouth if source == "mouth" else sim.mouth_flow, sim.dt,
                   start=start)
    r = int(round(ratio))
    ug, x = signal.resample_poly(ug, 1, r), signal.resample_poly(x, 1, r)
    if source == "radiated":
        x = np.diff(x, prepend=x[0]) * fs
    options.setdefault("lip", 0.97 if source == "radiated" else None)
    t = tu[0] + np.arange(len(ug)) / fs
    return iaif(x, fs, **options), t, ug
