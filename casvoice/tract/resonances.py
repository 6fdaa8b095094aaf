"""Resonances of the Webster FEM (spec §5): formants and pressure modes.

* **Dirichlet mouth** (π = 0 at s = L_VT, node N+1 dropped): the generalized symmetric
  eigenproblem ``K μ = ω² ρ M μ`` (zero control) gives real angular frequencies ω_n;
  ``F_n = ω_n/2π`` and the pressure modes ``π_n = Σ_k μ_{n,k} v_k``.
* **Resistive mouth** (3.11) with θ: eliminating ξ from (3.17) (ρ ξ̇ = μ) gives the quadratic
  eigenproblem ``(s² ρM + s ρR + K) μ = 0``; its complex roots ``s = −σ + iω`` come in
  conjugate pairs. We report the frequency ``F = ω/2π = Im(s)/2π`` and the −3 dB bandwidth
  ``B = 2σ/2π = −Re(s)/π`` (the full width at half power of the resonance peak of a
  lightly damped pole pair). Real (overdamped) roots and s = 0 are not resonances.

The uniform tube has the closed forms F_n = (2n − 1)c/4L (Dirichlet) and, for the resistive
mouth, the same F_n with B = (c/2πL) ln((1 + θ)/(1 − θ)) (θ < 1); the tests use both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .fem import TractSystem, tract_system


@dataclass(frozen=True)
class Resonances:
    """Resonances of one tract.

    frequencies_hz : F_n (Hz). bandwidths_hz : −3 dB bandwidths (Hz), ``None`` (Dirichlet).
    modes : pressure modes at the nodes, shape (N+1, count) (complex for the resistive
    mouth), each scaled so that its largest magnitude is 1 and the value at the glottis
    (s = 0) is real and positive. s : node positions (m). mouth : ``"dirichlet"`` or
    ``"resistive"``. poles : complex s_n (1/s) for the resistive mouth, else ``None``.
    """

    frequencies_hz: np.ndarray
    bandwidths_hz: np.ndarray | None
    modes: np.ndarray
    s: np.ndarray
    mouth: str
    poles: np.ndarray | None = None


def _normalise(modes):
    out = np.array(modes, dtype=complex if np.iscomplexobj(modes) else float)
    for j in range(out.shape[1]):
        v = out[:, j]
        ph = v[0] / abs(v[0]) if abs(v[0]) > 1e-14 * np.max(np.abs(v)) else 1.0
        v = v / ph
        out[:, j] = v / np.max(np.abs(v))
    return out


def dirichlet(system: TractSystem, count: int = 4) -> Resonances:
    """Formants and pressure modes with π = 0 at the mouth: ``K μ = ω² ρ M μ``."""
    M, K, _ = system.dense()
    n = M.shape[0] - 1
    count = int(min(count, n))
    w2, vec = sla.eigh(K[:n, :n], system.rho * M[:n, :n], subset_by_index=[0, count - 1])
    modes = np.vstack([vec, np.zeros((1, count))])
    return Resonances(np.sqrt(w2) / (2 * np.pi), None, _normalise(modes), system.s, "dirichlet")


def resistive(system: TractSystem, count: int = 4) -> Resonances:
    """Complex resonances with the resistive mouth: ``(s² ρM + s ρR + K) μ = 0``.

    Solved as the linear pencil ``[[0, I], [−K, −ρR]] z = s [[I, 0], [0, ρM]] z`` with
    ``z = (μ, sμ)``. Frequencies Im(s)/2π and bandwidths −Re(s)/π (Hz), sorted by frequency.
    """
    M, K, R = system.dense()
    n = M.shape[0]
    rho = system.rho
    eye, zero = np.eye(n), np.zeros((n, n))
    A = np.block([[zero, eye], [-K, -rho * R]])
    Bm = np.block([[eye, zero], [zero, rho * M]])
    vals, vecs = sla.eig(A, Bm)
    scale = np.max(np.abs(vals[np.isfinite(vals)]))
    keep = np.isfinite(vals) & (vals.imag > 1e-9 * scale)
    vals, vecs = vals[keep], vecs[:n, keep]
    order = np.argsort(vals.imag)[: int(count)]
    poles = vals[order]
    return Resonances(poles.imag / (2 * np.pi), -poles.real / np.pi, _normalise(vecs[:, order]),
                      system.s, "resistive", poles)


def resonances(geometry, n_elements: int = 100, count: int = 4, mouth: str = "dirichlet",
               curved: bool = True, theta: float = 0.06, rho: float = 1.2,
               c: float = 343.0) -> Resonances:
    """Resonances of a :class:`~casvoice.tract.TractGeometry` (N equal elements).

    ``mouth`` is ``"dirichlet"`` (π = 0) or ``"resistive"`` (p = θρcv, (3.11));
    ``curved=False`` ignores the curvature (Σ ≡ 1).
    """
    if mouth not in ("dirichlet", "resistive"):
        from ..errors import ParameterError

        raise ParameterError(f"mouth must be 'dirichlet' or 'resistive', got {mouth!r}")
    system = tract_system(geometry, n_elements, theta=theta, rho=rho, c=c, curved=curved)
    return dirichlet(system, count) if mouth == "dirichlet" else resistive(system, count)


def formants(geometry, n_elements: int = 100, count: int = 4, mouth: str = "dirichlet",
             curved: bool = True, **air) -> np.ndarray:
    """The first ``count`` formant frequencies (Hz); see :func:`resonances`."""
    return resonances(geometry, n_elements, count, mouth, curved, **air).frequencies_hz


def quarter_wave(length: float, count: int = 4, c: float = 343.0) -> np.ndarray:
    """(2n − 1) c / 4L (Hz), n = 1 … count: the uniform closed–open tube."""
    n = np.arange(1, count + 1)
    return (2 * n - 1) * c / (4 * length)
