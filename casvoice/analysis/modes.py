"""In-vacuo eigenfrequencies and eigenmodes of each fold (thesis Fig. 2.3).

Undamped, unloaded fold: ``M_j Ẅ + K_j W = 0`` (2.1) with ``M_j``, ``K_j`` of (2.5). Modes
solve the generalised eigenproblem ``K φ = ω² M φ`` (``scipy.linalg.eigh``), ``f = ω/2π``.
A mode shape ``φ = (w_j1, w_j2)`` lists the displacement at the narrow end ``x = L`` and at
the wide end ``x = 0``; the fold is a rigid rod, so it is displaced by
``w(x) = (x/L) w_j1 + (1 − x/L) w_j2`` (spec §1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ParameterError
from ..glottis import fold_matrices
from ..parameters import GlottisParameters

#: Components of a mode shape (largest 1) that differ by no more than this are equal: the
#: mode is a pure translation, with no node.
TRANSLATION_TOL = 1e-9


@dataclass(frozen=True)
class FoldModes:
    """Eigenmodes of one fold.

    Attributes
    ----------
    fold : int
        1 (lower) or 2 (upper).
    frequencies_hz : ndarray (2,)
        Natural frequencies (Hz), ascending.
    shapes : ndarray (2, 2)
        Column ``n`` is mode ``n`` as ``(w_j1, w_j2)``, scaled to max |component| = 1 with the
        largest component positive (dimensionless).
    mass_normalised : ndarray (2, 2)
        The same modes scaled to ``φᵀ M φ = 1`` (units kg^-1/2), same signs.
    M, K : ndarray (2, 2)
        Mass (kg) and stiffness (N/m) matrices (2.5).
    L : float
        Fold thickness (m).
    spring_x : (float, float)
        Spring positions ``L/2 + l``, ``L/2 − l`` (m).
    """

    fold: int
    frequencies_hz: np.ndarray
    shapes: np.ndarray
    mass_normalised: np.ndarray
    M: np.ndarray
    K: np.ndarray
    L: float
    spring_x: tuple[float, float]

    @property
    def omegas(self) -> np.ndarray:
        """Natural angular frequencies (rad/s)."""
        return 2 * math.pi * self.frequencies_hz

    def displacement(self, x, mode: int) -> np.ndarray:
        """Rod displacement ``w(x)`` of ``mode`` (0 or 1) at positions ``x`` (m), normalised."""
        w1, w2 = self.shapes[:, mode]
        x = np.asarray(x, dtype=float)
        return (x / self.L) * w1 + (1 - x / self.L) * w2

    def node(self, mode: int) -> float:
        """Position ``x`` (m) where the mode's displacement vanishes (may lie off the fold;
        ``inf`` for a pure translation). The shapes are scaled to a largest component of 1,
        so components equal to :data:`TRANSLATION_TOL` are equal: a symmetric fold's
        translation comes out of the eigensolver as [1, 1 − 1e-16], whose node would
        otherwise lie some 1e13 m away."""
        w1, w2 = self.shapes[:, mode]
        if abs(w1 - w2) <= TRANSLATION_TOL:
            return math.inf
        return float(self.L * w2 / (w2 - w1))

    def to_dict(self) -> dict:
        return {
            "fold": self.fold,
            "frequencies_hz": self.frequencies_hz.tolist(),
            "shapes": self.shapes.T.tolist(),  # one [w_j1, w_j2] per mode
            "nodes_x_m": [self.node(n) for n in range(2)],
        }


def fold_modes(params: GlottisParameters | None = None, fold: int = 1) -> FoldModes:
    """Eigenfrequencies (Hz) and mode shapes of fold ``fold`` in vacuo (no flow, no damping)."""
    params = GlottisParameters() if params is None else params
    M, K, _ = fold_matrices(params, fold)
    lam, phi = scipy.linalg.eigh(K, M)  # φᵀ M φ = I
    if np.any(lam <= 0):
        raise ParameterError(
            f"fold {fold} has a non-positive eigenvalue ω² = {lam.min():.3g} 1/s²: need "
            "k_j1, k_j2 > 0 and 0 < l < L/2 (parameters k{fold}1, k{fold}2, l)"
        )
    shapes = np.empty_like(phi)
    for n in range(phi.shape[1]):
        big = phi[np.argmax(np.abs(phi[:, n])), n]
        phi[:, n] *= np.sign(big)
        shapes[:, n] = phi[:, n] / abs(big)
    return FoldModes(
        fold=fold,
        frequencies_hz=np.sqrt(lam) / (2 * math.pi),
        shapes=shapes,
        mass_normalised=phi,
        M=M,
        K=K,
        L=params.L,
        spring_x=(params.L / 2 + params.l, params.L / 2 - params.l),
    )


def all_fold_modes(params: GlottisParameters | None = None) -> dict[str, FoldModes]:
    """``{"fold1": FoldModes, "fold2": FoldModes}``."""
    params = GlottisParameters() if params is None else params
    return {f"fold{j}": fold_modes(params, j) for j in (1, 2)}
