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

**Accuracy of the resistive poles.** ρM is ~10⁻¹² of K in SI units, so the textbook
linearisation ``[[0, I], [−K, −ρR]] z = s [[I, 0], [0, ρM]] z`` is badly scaled: QZ's
backward error (relative to the unit blocks) is a relative perturbation of ρM of ~10⁻⁴, and
the bandwidths came out with relative errors of 10⁻⁶–10⁻⁴ (uniform tube, N = 10–400) that
depend on the LAPACK build. :func:`resistive` therefore solves the *balanced* pencil
(s = γλ with γ² = ‖K‖/‖ρM‖, every block O(1); relative errors of Re s ~10⁻¹³ against a
40-digit solve of the same matrices) and then refines each wanted pole by Rayleigh-functional
iteration on the tridiagonal ``T(s) = s²ρM + sρR + K`` itself (complex symmetric, so the left
eigenvector is the right one transposed and the functional is stationary: its error is the
square of the eigenvector's), with ``μᵀKμ`` summed from differences of μ, free of the
cancellation of a smooth mode: Re s and Im s then agree with the 40-digit solve to ~10⁻¹⁶.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..constants import C_AIR, RHO_AIR
from ..errors import ParameterError
from .fem import TractArrays, TractSystem, tract_system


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

    Solved as the balanced linear pencil ``[[0, I], [−K/k, −γρR/k]] z = λ [[I, 0], [0,
    γ²ρM/k]] z`` with ``z = (μ, λμ)``, ``s = γλ``, ``k = max|K|``, ``γ² = k/max|ρM|``; each
    wanted pole is then refined on the tridiagonal problem (:func:`refine_pole`).
    Frequencies Im(s)/2π and bandwidths −Re(s)/π (Hz), sorted by frequency.
    """
    M, K, R = system.dense()
    n = M.shape[0]
    rho = system.rho
    k = np.max(np.abs(K))
    m = rho * np.max(np.abs(M))
    gamma = np.sqrt(k / m)
    eye, zero = np.eye(n), np.zeros((n, n))
    A = np.block([[zero, eye], [-K / k, -(gamma * rho / k) * R]])
    Bm = np.block([[eye, zero], [zero, (rho / m) * M]])
    vals, vecs = sla.eig(A, Bm)
    vals = gamma * vals
    scale = np.max(np.abs(vals[np.isfinite(vals)]))
    keep = np.isfinite(vals) & (vals.imag > 1e-9 * scale)
    vals, vecs = vals[keep], vecs[:n, keep]
    order = np.argsort(vals.imag)[: int(count)]
    pairs = [refine_pole(system.arrays, vals[j], vecs[:, j]) for j in order]
    poles = np.array([p for p, _ in pairs])
    modes = np.column_stack([v for _, v in pairs])
    return Resonances(
        poles.imag / (2 * np.pi),
        -poles.real / np.pi,
        _normalise(modes),
        system.s,
        "resistive",
        poles,
    )


def _rayleigh_functional(a: TractArrays, v, near):
    """The root nearest ``near`` of vᵀT(z)v = 0 (unconjugated), T(z) = z²ρM + zρR + K.

    vᵀKv is summed as Σ_i (row sum of K)_i v_i² − Σ_i K_{i,i+1} (v_i − v_{i+1})², exact
    algebra for a symmetric tridiagonal K; the row sums of the Webster K vanish (constants
    are in its kernel), so no cancellation between the diagonal and off-diagonal terms.
    """
    vv = v * v
    qa = a.rho * (a.m_diag @ vv + 2 * (a.m_off @ (v[:-1] * v[1:])))
    qb = a.rho * (a.r_diag @ vv)
    row = a.k_diag + np.concatenate([a.k_off, [0.0]]) + np.concatenate([[0.0], a.k_off])
    qc = row @ vv - a.k_off @ (np.diff(v) ** 2)
    disc = np.sqrt(qb * qb - 4 * qa * qc + 0j)
    q = -(qb + disc) / 2 if abs(qb + disc) >= abs(qb - disc) else -(qb - disc) / 2
    roots = (q / qa, qc / q)
    return min(roots, key=lambda z: abs(z - near))


def refine_pole(arrays: TractArrays, pole, vector, iterations: int = 2):
    """Refine an eigenpair (s, μ) of ``(s²ρM + sρR + K) μ = 0`` (tridiagonal, from
    :class:`~casvoice.tract.fem.TractArrays`): Rayleigh functional, then ``iterations``
    steps of μ ← T(s)⁻¹ T'(s) μ, s ← Rayleigh functional (O(N) each).

    Returns ``(s, μ)`` with μ scaled to max |μ_i| = 1. The functional's error is quadratic in
    the eigenvector's, so one step from the pencil's pair already reaches rounding.
    """
    a = arrays
    v = np.asarray(vector, dtype=complex)
    v = v / v[np.argmax(np.abs(v))]
    s = complex(_rayleigh_functional(a, v, complex(pole)))
    for _ in range(int(iterations)):
        s2 = s * s
        off = s2 * a.rho * a.m_off + a.k_off
        band = np.zeros((3, len(v)), dtype=complex)
        band[0, 1:] = off
        band[1] = s2 * a.rho * a.m_diag + s * a.rho * a.r_diag + a.k_diag
        band[2, :-1] = off
        dv = 2 * s * a.rho * (a.m_diag * v) + a.rho * (a.r_diag * v)
        dv[:-1] += 2 * s * a.rho * (a.m_off * v[1:])
        dv[1:] += 2 * s * a.rho * (a.m_off * v[:-1])
        try:
            y = sla.solve_banded((1, 1), band, dv)
        except np.linalg.LinAlgError:  # T(s) exactly singular: s, v are already exact
            break
        if not np.all(np.isfinite(y)):
            break
        v = y / y[np.argmax(np.abs(y))]
        s = complex(_rayleigh_functional(a, v, s))
    return s, v


def first_resistive(system: TractSystem, iterations: int = 8) -> tuple[float, float]:
    """F1 and its bandwidth B1 (Hz) with the resistive mouth, by refining the Dirichlet
    mode (a tridiagonal eigenproblem, O(N) refinement steps) instead of solving the whole
    2(N+1) pencil as :func:`resistive` does: ~30× cheaper, the same pole to rounding
    (tests/test_tract_resonances.py). For sweeps that need only the first resonance."""
    d = dirichlet(system, count=1)
    pole, _ = refine_pole(system.arrays, 2j * np.pi * d.frequencies_hz[0], d.modes[:, 0],
                          iterations)
    return float(pole.imag / (2 * np.pi)), float(-pole.real / np.pi)


def resonances(
    geometry,
    n_elements: int = 100,
    count: int = 4,
    mouth: str = "dirichlet",
    curved: bool = True,
    theta: float = 0.06,
    rho: float = RHO_AIR,
    c: float = C_AIR,
) -> Resonances:
    """Resonances of a :class:`~casvoice.tract.TractGeometry` (N equal elements).

    ``mouth`` is ``"dirichlet"`` (π = 0) or ``"resistive"`` (p = θρcv, (3.11));
    ``curved=False`` ignores the curvature (Σ ≡ 1).
    """
    if mouth not in ("dirichlet", "resistive"):
        raise ParameterError(f"mouth must be 'dirichlet' or 'resistive', got {mouth!r}")
    system = tract_system(geometry, n_elements, theta=theta, rho=rho, c=c, curved=curved)
    return dirichlet(system, count) if mouth == "dirichlet" else resistive(system, count)


def formants(
    geometry,
    n_elements: int = 100,
    count: int = 4,
    mouth: str = "dirichlet",
    curved: bool = True,
    **air,
) -> np.ndarray:
    """The first ``count`` formant frequencies (Hz); see :func:`resonances`."""
    return resonances(geometry, n_elements, count, mouth, curved, **air).frequencies_hz


def quarter_wave(length: float, count: int = 4, c: float = C_AIR) -> np.ndarray:
    """(2n − 1) c / 4L (Hz), n = 1 … count: the uniform closed–open tube."""
    n = np.arange(1, count + 1)
    return (2 * n - 1) * c / (4 * length)
