"""Figure of the in-vacuo fold modes (thesis Fig. 2.3)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..parameters import GlottisParameters
from .modes import all_fold_modes


def plot_fold_modes(params: GlottisParameters | None = None, amplitude: float = 0.3) -> Figure:
    """Each fold's two eigenmodes: the rod from ``x = 0`` to ``x = L`` (mm) at rest and
    displaced by ``± amplitude · L`` times the normalised mode shape, with the point masses
    (x = 0, L/2, L) and the spring positions (L/2 ± l) marked, titled by the frequency (Hz).
    """
    params = GlottisParameters() if params is None else params
    modes = all_fold_modes(params)
    fig = Figure(figsize=(9, 5.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    x = np.linspace(0.0, params.L, 50)
    x_mass = np.array([0.0, params.L / 2, params.L])
    scale = amplitude * params.L * 1e3  # mm per unit of normalised shape
    for row, fm in enumerate(modes.values()):
        for n in range(2):
            ax = axes[row, n]
            ax.plot(x * 1e3, 0 * x, color="0.6", ls="--", lw=1, label="rest")
            for sign, style in ((1, "-"), (-1, ":")):
                ax.plot(x * 1e3, sign * scale * fm.displacement(x, n), color="C0", ls=style,
                        lw=2, label="mode" if sign > 0 else "opposite phase")
                ax.plot(x_mass * 1e3, sign * scale * fm.displacement(x_mass, n), "o",
                        color="C1", ms=5 if sign > 0 else 3)
            for xs in fm.spring_x:
                ax.axvline(xs * 1e3, color="C2", lw=0.8, alpha=0.7)
            ax.set_title(f"fold {fm.fold}, mode {n + 1}: {fm.frequencies_hz[n]:.2f} Hz")
            ax.grid(alpha=0.3)
            if row == 1:
                ax.set_xlabel("x (mm)  [x = 0 wide end, x = L narrow end]")
            if n == 0:
                ax.set_ylabel("displacement (mm, scaled)")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle("In-vacuo eigenmodes of the folds (springs: green lines; masses: dots)")
    return fig
