"""The tract's TR-BDF2 step in its eigenbasis: ~N decoupled 2 × 2 updates instead of two
tridiagonal products and solves.

The semi-discrete tract (3.17), ρ ξ̇ = μ and M μ̇ = −K ξ − R μ + b, b = e₁ A(0) v_o/2, is the
linear system ẏ = A y + B v_o on y = (ξ, μ) (2(N+1) numbers) with constant A. TR-BDF2
applied to it (:class:`~casvoice.tract.steps.TRBDF2`) is, for any step h, a rational
function of hA: every eigenvector of A is an eigenvector of the step. In the real basis
Q of A's eigenvectors (a complex pair's real and imaginary parts; real eigenvalues two by
two), A Q = Q blockdiag(A_b), the step splits into one real 2 × 2 update per block b:

    TR over γh:   (I − W) z_γ = (I + W) z + (γh/2) β (v₀ + v_γ),   W = (γh/2) A_b,
    BDF2:         (I − W) z'  = a z_γ + b z + (γh/2) β v₁,

v_γ = v₀ + γ(v₁ − v₀), a, b the BDF2 extrapolation's weights (the same stages as the nodal
step, ``derivations/webster.py`` §5) and β = Q⁻¹B. A full step of the fixed Δt is then
z' = T_b z + P₀ v₀ + P₁ v₁ with 8 numbers per block precomputed (:meth:`ModalBasis.full`,
from :func:`block_step` itself on unit inputs), and the nodal pressures the coupled model
reads are rows of Q: μ_1 (the glottis' p_c), μ_{N+1} and the mouth velocity. No serial
chain: the nodal step's substitutions wait node after node.

Q is well conditioned once its columns are scaled in the energy norm
μᵀMμ + ρ ξᵀKξ (cond ≈ 190 for the ``oe`` tract at N = 100, against ~10⁷ unscaled), so the
modal step equals the nodal one to ~1e-11 relative (``tests/test_tract_modal.py``); for
the coupled step each block is recombined to read μ_1 and the mouth velocity as plain sums
(:meth:`ModalBasis.normalised`).
Every formula runs on NumPy arrays and on CasADi SX/MX (blocks as vectors, elementwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._generated import webster as W
from ..errors import ParameterError

_GAMMA = float(W.TRBDF2_GAMMA)
_A_STAGE = float(W.bdf2_extrapolation(1.0, 0.0))
_B_OLD = float(W.bdf2_extrapolation(0.0, 1.0))


def block_step(A, beta, z, v0, v1, h):
    """One TR-BDF2 step of length ``h`` (s) on every 2 × 2 block at once.

    ``A`` = (A11, A12, A21, A22) (1/s), ``beta`` = (β1, β2) and ``z`` = (z1, z2): arrays (or
    CasADi vectors) with one entry per block, or numbers; ``v0``, ``v1`` the input v_o (m/s)
    at the step's start and end. Returns (z1', z2'). The two stages as in the module text,
    each solved with the block's (I − W)⁻¹ (its adjugate over its determinant)."""
    k = _GAMMA * h / 2
    w11, w12, w21, w22 = (k * a for a in A)
    n11, n22 = 1 - w11, 1 - w22
    inv_det = 1 / (n11 * n22 - w12 * w21)
    b1, b2 = beta

    def solve(r1, r2):  # (I − W)⁻¹ r
        return (n22 * r1 + w12 * r2) * inv_det, (w21 * r1 + n11 * r2) * inv_det

    load_tr = k * (v0 + v0 + _GAMMA * (v1 - v0))
    z1, z2 = z
    g1, g2 = solve(z1 + w11 * z1 + w12 * z2 + load_tr * b1,
                   z2 + w21 * z1 + w22 * z2 + load_tr * b2)
    load_bdf = k * v1
    return solve(_A_STAGE * g1 + _B_OLD * z1 + load_bdf * b1,
                 _A_STAGE * g2 + _B_OLD * z2 + load_bdf * b2)


@dataclass(frozen=True)
class FullModal:
    """The full step of one Δt in the blocks: z' = T z + P₀ v₀ + P₁ v₁, per block
    ``T`` = (T11, T12, T21, T22), ``P0`` = (P0₁, P0₂), ``P1`` likewise (arrays of n_blocks)."""

    T: tuple
    P0: tuple
    P1: tuple


@dataclass(frozen=True)
class ModalBasis:
    """The real eigenbasis of a tract's semi-discrete system (module text).

    Q : (2n, 2n) columns, block b's two columns at 2b, 2b + 1 (y = Q z on y = (ξ, μ), ξ in
    m²/s, μ in Pa); Q_inv : its inverse; A : the blocks' (A11, A12, A21, A22) (1/s, arrays
    of n_blocks = n); beta : (β1, β2) = Q⁻¹B per block; n : the nodes N + 1.
    """

    Q: np.ndarray
    Q_inv: np.ndarray
    A: tuple
    beta: tuple
    n: int

    def to_modal(self, xi, mu) -> np.ndarray:
        """z (2n, block-interleaved) of the nodal (ξ, μ) (vectors, or columns (n, k))."""
        return self.Q_inv @ np.concatenate([xi, mu], axis=0)

    def to_nodal(self, z):
        """(ξ, μ) of the modal ``z`` (a vector, or columns (2n, k))."""
        y = self.Q @ z
        return y[: self.n], y[self.n:]

    def step(self, z, v0, v1, h):
        """The TR-BDF2 step of length ``h`` (s) on the modal ``z`` (vector or (2n, k) columns;
        ``v0``, ``v1`` numbers or (k,) per column)."""
        zb = (z[0::2], z[1::2])
        out = np.empty_like(np.asarray(z, float))
        out[0::2], out[1::2] = block_step(self.A, self.beta, zb, v0, v1, h)
        return out

    def normalised(self, rows: np.ndarray, general: int = 1) -> ModalBasis:
        """The same basis with each block's two columns recombined so that the two nodal
        readings ``rows`` ((2, 2n): rows of y = Q z, e.g. μ_1 and the mouth velocity) of
        block b read (1, 0) and (0, 1): z₁ of a block is then its share of the first reading,
        z₂ of the second, and each reading is a plain sum over the blocks (no multiplies).
        A block's A_b becomes Φ A_b Φ⁻¹ (Φ: the readings' 2 × 2 on its columns), its β Φ β.
        The last ``general`` blocks (the real pair, where the two readings are nearly
        dependent) are left as they are. ParameterError where a block's readings are
        dependent (the recombination would lose digits)."""
        Q, Q_inv = self.Q.copy(), self.Q_inv.copy()
        A = [a.copy() for a in self.A]
        beta = [b.copy() for b in self.beta]
        for b in range(self.n - general):
            j = slice(2 * b, 2 * b + 2)
            phi = rows[:, j]
            sin = abs(np.linalg.det(phi)) / np.prod(np.linalg.norm(phi, axis=1))
            if not sin > _MIN_SIN:
                raise ParameterError(f"the tract's mode {b} reads μ_1 and the mouth velocity "
                                     f"nearly alike (sin {sin:.2g}): no normalised basis")
            phi_inv = np.linalg.inv(phi)
            Q[:, j] = Q[:, j] @ phi_inv
            Q_inv[j] = phi @ Q_inv[j]
            Ab = phi @ np.array([[A[0][b], A[1][b]], [A[2][b], A[3][b]]]) @ phi_inv
            A[0][b], A[1][b], A[2][b], A[3][b] = Ab.ravel()
            beta[0][b], beta[1][b] = phi @ np.array([beta[0][b], beta[1][b]])
        return ModalBasis(Q, Q_inv, tuple(A), tuple(beta), self.n)

    def full(self, dt: float) -> FullModal:
        """The full step of ``dt`` (s) as its per-block coefficients, from :func:`block_step`
        applied to the unit state and unit inputs (the step is linear)."""
        one, zero = np.ones(self.n), np.zeros(self.n)
        c1 = block_step(self.A, self.beta, (one, zero), 0.0, 0.0, dt)
        c2 = block_step(self.A, self.beta, (zero, one), 0.0, 0.0, dt)
        p0 = block_step(self.A, self.beta, (zero, zero), 1.0, 0.0, dt)
        p1 = block_step(self.A, self.beta, (zero, zero), 0.0, 1.0, dt)
        return FullModal((c1[0], c2[0], c1[1], c2[1]), p0, p1)


def system_matrices(arrays):
    """(A, B) of ẏ = A y + B v_o, y = (ξ, μ), for the tract ``arrays`` (a
    :class:`~casvoice.tract.fem.TractArrays` in NumPy), dense."""
    a = arrays
    n = len(a.m_diag)
    M = np.diag(a.m_diag) + np.diag(a.m_off, 1) + np.diag(a.m_off, -1)
    K = np.diag(a.k_diag) + np.diag(a.k_off, 1) + np.diag(a.k_off, -1)
    MinvK = np.linalg.solve(M, K)
    MinvR = np.linalg.solve(M, np.diag(a.r_diag))
    rho = float(a.rho)
    A = np.block([[np.zeros((n, n)), np.eye(n) / rho], [-MinvK, -MinvR]])
    e1 = np.zeros(n)
    e1[0] = float(a.a_inlet) / 2  # b = e₁ A(0) v_o/2, (3.18)
    B = np.concatenate([np.zeros(n), np.linalg.solve(M, e1)])
    return A, B


# an eigenvalue whose imaginary part is below this fraction of its modulus (or of the
# largest one's, for the zero mode) is real
_REAL_TOL = 1e-9
# the basis is refused beyond this condition number (cond × 1e-16 is the relative error it
# costs): it grows with θ, 2e2 at 0.06, 1e6 near 1e3, and the system at θ = inf (R = 0) is
# defective (its double eigenvalue 0 has one eigenvector)
_MAX_COND = 1e6
# ModalBasis.normalised refuses a block whose two readings' angle has a sine below this (the
# recombination would lose digits; e.g. a second real pair): the nodal step runs instead
_MIN_SIN = 0.05


def modal_basis(arrays) -> ModalBasis:
    """The :class:`ModalBasis` of a tract (NumPy :class:`~casvoice.tract.fem.TractArrays`).

    Complex eigenvalues α ± iω give one block each, A_b = [[α, ω], [−ω, α]] on the real and
    imaginary parts of the eigenvector of α + iω; real eigenvalues (the constant potential's
    0 and the mouth's overdamped modes; always an even number, 2n being even) are paired in
    ascending order, A_b diagonal. Columns scaled to unit energy norm (module text)."""
    from scipy.linalg import eig  # on demand, like the LDLᵀ factors

    A, B = system_matrices(arrays)
    n = len(arrays.m_diag)
    # in the energy-scaled coordinates D y, where the basis is well conditioned: there the
    # eigenvectors and the inverse are computed (unscaled, cond(Q) ~ 1e7 costs digits)
    d = np.concatenate([np.sqrt(float(arrays.rho) * np.asarray(arrays.k_diag, float)),
                        np.sqrt(np.asarray(arrays.m_diag, float))])
    lam, V = eig(d[:, None] * A / d[None, :])
    scale = np.abs(lam).max()
    real = np.abs(lam.imag) <= _REAL_TOL * np.maximum(np.abs(lam), scale * 1e-12)
    upper = ~real & (lam.imag > 0)
    reals = np.flatnonzero(real)[np.argsort(lam[real].real)]
    if len(reals) % 2 or 2 * upper.sum() + len(reals) != 2 * n:
        raise ParameterError(f"the tract's eigenvalues do not pair up ({len(reals)} real, "
                             f"{upper.sum()} complex pairs for {2 * n} states)")
    cols, blocks = [], []
    for k in np.flatnonzero(upper)[np.argsort(np.abs(lam[upper]))]:
        # a complex pair's two columns share one scale (keeps A_b's form)
        v = V[:, k] / np.linalg.norm(V[:, k])
        cols += [v.real, v.imag]
        al, om = lam[k].real, lam[k].imag
        blocks.append((al, om, -om, al))
    for j, k in zip(reals[0::2], reals[1::2]):
        cols += [V[:, j].real / np.linalg.norm(V[:, j].real),
                 V[:, k].real / np.linalg.norm(V[:, k].real)]
        blocks.append((lam[j].real, 0.0, 0.0, lam[k].real))
    Qs = np.column_stack(cols)
    cond = np.linalg.cond(Qs)
    if not cond < _MAX_COND:
        raise ParameterError(f"the tract's eigenbasis is ill-conditioned (cond {cond:.3g}; a "
                             f"defective system such as θ = inf): use the nodal step")
    Qs_inv = np.linalg.inv(Qs)
    Q, Q_inv = Qs / d[:, None], Qs_inv * d[None, :]
    beta = Qs_inv @ (d * B)
    Ab = tuple(np.array(c) for c in zip(*blocks))
    return ModalBasis(Q, Q_inv, Ab, (beta[0::2], beta[1::2]), n)
