"""Figures of the vocal tract (spec §9 item 4): geometry along s and the pressure modes.

Each function returns a :class:`matplotlib.figure.Figure` (nothing is shown or saved).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from .resonances import Resonances, resonances


def plot_geometry(geometry, fig: Figure | None = None) -> Figure:
    """Area, hydraulic radius vs √(A/π), curvature ratio η along s, and the centerline
    (2-D, or a 3-D axis for a 3-D centerline)."""
    fig = fig or Figure(figsize=(10, 6.5), layout="constrained")
    s_cm = geometry.s * 100
    ax = fig.subplots(2, 2)
    ax[0, 0].plot(s_cm, geometry.area * 1e4)
    ax[0, 0].set(xlabel="s (cm)", ylabel="area A (cm²)", title="Area function")
    ax[0, 1].plot(s_cm, geometry.hydraulic_radius * 1e3, label="r_h = 2A/C")
    ax[0, 1].plot(s_cm, np.sqrt(geometry.area / np.pi) * 1e3, "--", label="√(A/π)")
    ax[0, 1].set(xlabel="s (cm)", ylabel="radius (mm)", title="Hydraulic radius")
    ax[0, 1].legend()
    ax[1, 0].plot(s_cm, geometry.eta)
    ax[1, 0].set(xlabel="s (cm)", ylabel="η = √(A/π) κ", title="Curvature ratio",
                 ylim=(0, max(1.05 * geometry.max_eta, 0.05)))
    pts = geometry.centerline_points()
    if pts.shape[1] == 3:
        ax[1, 1].remove()
        a3 = fig.add_subplot(2, 2, 4, projection="3d")
        a3.plot(*(pts.T * 100))
        a3.set(xlabel="x (cm)", ylabel="y (cm)", zlabel="z (cm)", title="Centerline")
    else:
        ax[1, 1].plot(pts[:, 0] * 100, pts[:, 1] * 100)
        ax[1, 1].plot(*(pts[0] * 100), "o", label="glottis")
        ax[1, 1].plot(*(pts[-1] * 100), "s", label="mouth")
        ax[1, 1].set(xlabel="x (cm)", ylabel="y (cm)", title="Centerline", aspect="equal")
        ax[1, 1].legend()
    fig.suptitle(f"Vocal tract geometry: {geometry.name} (L = {geometry.length * 100:.1f} cm)")
    return fig


def plot_pressure_modes(geometry=None, count: int = 4, result: Resonances | None = None,
                        fig: Figure | None = None, **kwargs) -> Figure:
    """Pressure modes π_n(s) (normalised, real part for the resistive mouth) with their
    frequencies; pass a precomputed ``result`` or a geometry (``kwargs`` to
    :func:`~casvoice.tract.resonances.resonances`)."""
    if result is None:
        result = resonances(geometry, count=count, **kwargs)
    fig = fig or Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.subplots()
    for j, f in enumerate(result.frequencies_hz):
        label = f"F{j + 1} = {f:.0f} Hz"
        if result.bandwidths_hz is not None:
            label += f" (B = {result.bandwidths_hz[j]:.0f} Hz)"
        ax.plot(result.s * 100, np.real(result.modes[:, j]), label=label)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set(xlabel="s from the glottis (cm)", ylabel="pressure mode (normalised)",
           title=f"Pressure modes, {result.mouth} mouth")
    ax.legend()
    return fig


def plot_formant_table(rows: dict, fig: Figure | None = None) -> Figure:
    """Grouped bars of formants: ``rows`` maps a label to a sequence of F_n (Hz)."""
    fig = fig or Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    width = 0.8 / max(len(rows), 1)
    for i, (label, f) in enumerate(rows.items()):
        x = np.arange(len(f)) + i * width
        ax.bar(x, f, width, label=label)
    ax.set_xticks(np.arange(len(next(iter(rows.values())))) + 0.4 - width / 2)
    ax.set_xticklabels([f"F{n + 1}" for n in range(len(next(iter(rows.values()))))])
    ax.set(ylabel="frequency (Hz)")
    ax.legend()
    return fig
