"""One function per figure of the thesis (spec §9); each returns a matplotlib Figure.

Uses the non-interactive Agg backend unless one is already chosen, so the CLI and the
tests run headless.
"""

from __future__ import annotations

import matplotlib

if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
    try:
        matplotlib.use("Agg", force=False)
    except Exception:  # pragma: no cover - a GUI backend is already active
        pass

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .analysis.metrics import pulse_metrics  # noqa: E402


def _window(sim, span: float | None):
    if span is None:
        return np.ones_like(sim.t, dtype=bool)
    return sim.t >= sim.t[-1] - span


def glottis_positions(sim, span: float | None = 0.05):
    """Fig. 2.4: narrow-end positions w11, w21, wide-end positions w12, w22 and the glottal area."""
    w = _window(sim, span)
    t = sim.t[w] * 1e3
    fig, ax = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True, constrained_layout=True)
    ax[0].plot(t, sim.state("w11")[w] * 1e3, label="$w_{11}$ (lower fold)")
    ax[0].plot(t, sim.state("w21")[w] * 1e3, label="$w_{21}$ (upper fold)")
    ax[0].set_ylabel("narrow end (mm)")
    ax[1].plot(t, sim.state("w12")[w] * 1e3, label="$w_{12}$")
    ax[1].plot(t, sim.state("w22")[w] * 1e3, label="$w_{22}$")
    ax[1].set_ylabel("wide end (mm)")
    ax[2].plot(t, sim.glottal_area[w] * 1e6, color="k")
    ax[2].set_ylabel("glottal area (mm²)")
    ax[2].set_xlabel("time (ms)")
    for a in ax[:2]:
        a.legend(loc="upper right", fontsize=8)
    m = pulse_metrics(sim)
    fig.suptitle(
        f"{sim.scheme} scheme, dt = {sim.dt:g} s: F0 = {m.f0_hz:.1f} Hz, OQ = {m.open_quotient:.2f}, "
        f"mean flow = {m.mean_flow_lps:.3f} L/s"
    )
    return fig


def one_pulse(sim):
    """Fig. 2.5: one pulse of glottal flow and area (the last whole period)."""
    opens = sim.switch_times[sim.switch_to_open]
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    if len(opens) >= 2:
        a, b = opens[-2], opens[-1]
    else:
        a, b = sim.t[0], sim.t[-1]
    w = (sim.t >= a) & (sim.t <= b)
    t = (sim.t[w] - a) * 1e3
    ax.plot(t, sim.flow[w] * 1e3, label="flow $A_o v_o$ (L/s)")
    ax2 = ax.twinx()
    ax2.plot(t, sim.glottal_area[w] * 1e6, "--", color="C1", label="area (mm²)")
    ax.set_xlabel("time from opening (ms)")
    ax.set_ylabel("flow (L/s)")
    ax2.set_ylabel("glottal area (mm²)")
    fig.legend(loc="upper left", fontsize=8)
    return fig


def phase_portraits(sim, span: float | None = 0.1):
    """Fig. 2.6: phase portraits (w11, w12) and (w12, w22) (mm)."""
    w = _window(sim, span)
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.8), constrained_layout=True)
    ax[0].plot(sim.state("w11")[w] * 1e3, sim.state("w12")[w] * 1e3, lw=0.8)
    ax[0].set_xlabel("$w_{11}$ (mm)")
    ax[0].set_ylabel("$w_{12}$ (mm)")
    ax[1].plot(sim.state("w12")[w] * 1e3, sim.state("w22")[w] * 1e3, lw=0.8, color="C2")
    ax[1].set_xlabel("$w_{12}$ (mm)")
    ax[1].set_ylabel("$w_{22}$ (mm)")
    return fig


def glottis_summary(sim, span: float | None = 0.05):
    """The CLI's figure: positions, glottal area, flow, and the (w11, w12) phase portrait."""
    w = _window(sim, span)
    t = sim.t[w] * 1e3
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), constrained_layout=True)
    ax[0, 0].plot(t, sim.state("w11")[w] * 1e3, label="$w_{11}$")
    ax[0, 0].plot(t, sim.state("w21")[w] * 1e3, label="$w_{21}$")
    ax[0, 0].plot(t, sim.state("w12")[w] * 1e3, label="$w_{12}$")
    ax[0, 0].plot(t, sim.state("w22")[w] * 1e3, label="$w_{22}$")
    ax[0, 0].set_ylabel("displacement (mm)")
    ax[0, 0].legend(fontsize=8, ncol=2)
    ax[1, 0].plot(t, sim.glottal_area[w] * 1e6, color="k")
    ax[1, 0].set_ylabel("glottal area (mm²)")
    ax[1, 0].set_xlabel("time (ms)")
    ax[0, 1].plot(t, sim.flow[w] * 1e3, color="C3")
    ax[0, 1].set_ylabel("glottal flow (L/s)")
    ax[0, 1].set_xlabel("time (ms)")
    ax[1, 1].plot(sim.state("w11")[w] * 1e3, sim.state("dw11")[w], lw=0.8)
    ax[1, 1].set_xlabel("$w_{11}$ (mm)")
    ax[1, 1].set_ylabel("$\\dot w_{11}$ (m/s)")
    m = pulse_metrics(sim)
    fig.suptitle(
        f"glottis, {sim.scheme} scheme: F0 = {m.f0_hz:.1f} Hz, OQ = {m.open_quotient:.2f}, "
        f"mean flow {m.mean_flow_lps:.3f} L/s, skew {m.pulse_skew:.2f}"
    )
    return fig
