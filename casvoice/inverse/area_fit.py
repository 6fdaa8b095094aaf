"""An area function fitted to measured formants (issue 10 §3): the inverse of the Webster
eigenproblem, on the same FEM assembly as the simulations.

The tract keeps its centerline (length, curvature, hence its bends) and the aspect ratio of
its sections; its area function becomes

    A(s) = A_start(s) · exp(Σ_k c_k (1 − cos(kπ s/L))),   k = 1 … K,

a smooth multiplicative change of a starting shape that leaves A(0) exactly where it was
(every basis function vanishes at the glottis) and stays positive. The K coefficients are
found by least squares (:func:`scipy.optimize.least_squares`, trust region) on

* the relative formant errors F_i/F_i* − 1 (Dirichlet mouth, uncurved or curved as asked;
  :func:`casvoice.tract.resonances.formants`),
* the relative error of the lumped inertance ρ∫ds/A (spec §8), weighted :data:`INERTANCE_WEIGHT`
  so that it is held to ~1e-8 where given,
* and a small penalty k²·c_k (weight ``smoothing``): with more coefficients than targets the
  problem is underdetermined, and the penalty picks the smoothest, smallest change.

The Jacobian is a finite difference: each evaluation is one banded eigenproblem of N + 1
nodes (~1 ms at N = 100).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..constants import RHO_AIR
from ..errors import ParameterError
from ..tract.resonances import formants
from ..tract.tube import TractGeometry

#: Weight of the inertance residual against the formants'.
INERTANCE_WEIGHT = 100.0


@dataclass
class AreaFit:
    """The fitted tract: ``geometry``; ``formants_hz`` (uncurved or curved as fitted) against
    ``targets_hz`` and their ``relative_errors``; ``inertance`` (kg/m⁴, ρ∫ds/A) and ``a0``
    (m², A(0)); ``coefficients`` c_k; ``cost`` (least squares' ½‖r‖²); ``nfev``."""

    geometry: TractGeometry
    formants_hz: np.ndarray
    targets_hz: np.ndarray
    relative_errors: np.ndarray
    inertance: float
    a0: float
    coefficients: np.ndarray
    cost: float
    nfev: int


def _basis(s: np.ndarray, length: float, k: int) -> np.ndarray:
    u = s / length
    return np.array([1 - np.cos(j * np.pi * u) for j in range(1, k + 1)])


def reshaped(start: TractGeometry, coefficients, name: str | None = None,
             perimeter_scale: bool = True) -> TractGeometry:
    """``start`` with its area multiplied by exp(Σ c_k (1 − cos(kπ s/L))); the perimeter
    scales with √(area factor), keeping each section's shape (its aspect ratio)."""
    c = np.asarray(coefficients, float)
    s = np.asarray(start.s, float)
    factor = np.exp(c @ _basis(s, start.length, c.size)) if c.size else np.ones_like(s)
    area = np.asarray(start.area, float) * factor
    perim = np.asarray(start.circumference, float) * (np.sqrt(factor) if perimeter_scale else 1)
    return TractGeometry(s, area, perim, np.asarray(start.curvature, float),
                         name=name or start.name, source=f"area fit of {start.name}")


def fit_area_function(start: TractGeometry, targets_hz, *, n_basis: int = 6,
                      inertance: float | None = None, curved: bool = False,
                      n_elements: int = 100, smoothing: float = 1e-4,
                      name: str | None = None, rho: float = RHO_AIR) -> AreaFit:
    """Fit ``start``'s area function to the formants ``targets_hz`` (Hz, F1, F2, …; Dirichlet
    mouth; ``curved`` says whether the fitted formants include the curvature), keeping A(0)
    and, if given, the lumped ``inertance`` ρ∫ds/A (kg/m⁴). See the module text."""
    targets = np.asarray(targets_hz, float)
    if targets.ndim != 1 or targets.size == 0 or not np.all(targets > 0):
        raise ParameterError(f"targets_hz must be positive formant frequencies, got {targets_hz}")
    if np.any(np.diff(targets) <= 0):
        raise ParameterError(f"targets_hz must increase (F1 < F2 < …), got {targets_hz}")
    if n_basis < 1:
        raise ParameterError(f"n_basis must be at least 1, got {n_basis}")
    if inertance is not None and not inertance > 0:
        raise ParameterError(f"inertance must be positive (kg/m^4), got {inertance}")
    k = np.arange(1, n_basis + 1)

    def model(c):
        g = reshaped(start, c, name)
        f = formants(g, n_elements, count=targets.size, curved=curved)
        return g, f

    def residual(c):
        g, f = model(c)
        r = [f / targets - 1, np.sqrt(smoothing) * k**2 * c]
        if inertance is not None:
            r.append([INERTANCE_WEIGHT * (g.inertance(rho) / inertance - 1)])
        return np.concatenate(r)

    sol = least_squares(residual, np.zeros(n_basis), method="trf", x_scale=1.0,
                        diff_step=1e-7, xtol=1e-14, ftol=1e-14, gtol=1e-14, max_nfev=2000)
    g, f = model(sol.x)
    return AreaFit(g, f, targets, f / targets - 1, float(g.inertance(rho)), float(g.area[0]),
                   sol.x, float(sol.cost), int(sol.nfev))
