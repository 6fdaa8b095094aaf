"""The coupled source–tract model as data (spec §6): glottis parameters + a tract geometry.

Glottis → v_o → Webster load b_1 = A(0) v_o/2 → p_c = μ_1 → back into the force through
c_p p_c (2.20)–(2.21). ``feedback=False`` is the feed-forward model: p_c is computed but
not fed back. The flow's lumped constants A_o, A_m, C_iner (and, optionally, C_VT) come from
the geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import ParameterError
from .parameters import THESIS_INITIAL_STATE, GlottisParameters
from .tract.fem import TractSystem, cn_matrices, ldl_factor, tract_system
from .tract.geometry import TractGeometry, load

# The reference MATLAB code's p_c coupling: p_c scaled by 0.0817 and c_p replaced by
# Y² h/(2L) with Y = 5.4e-3 m (spec §6).
REFERENCE_PC_GAIN = 0.0817
REFERENCE_Y = 5.4e-3


@dataclass(frozen=True, eq=False)
class CoupledModel:
    """Glottis + Webster tract.

    glottis : glottis parameters; A_o, A_m, C_iner are overwritten from ``geometry``
    geometry : the vocal tract (:class:`~casvoice.tract.TractGeometry`)
    feedback : feed p_c back into the fold force (False: feed-forward)
    n_elements : FEM elements N (100 in the thesis)
    theta : normalized mouth resistance θ (1)
    curved : use the curvature correction Σ (False: Σ ≡ 1)
    C_VT : tract viscous loss (kg/(m² s)); ``None`` takes the geometry's value. The thesis
        found it negligible (spec §8) and the default is 0.
    pc_coupling : ``"spec"`` (c_p from the equations) or ``"reference"`` (the MATLAB code's
        0.0817 · Y² h/(2L) in place of c_p)
    initial_state : 9 glottis states (m, m/s); the tract starts at rest
    """

    glottis: GlottisParameters = field(default_factory=GlottisParameters)
    geometry: TractGeometry = field(default_factory=lambda: load("oe"))
    feedback: bool = True
    n_elements: int = 100
    theta: float = 0.06
    curved: bool = True
    C_VT: float | None = 0.0
    pc_coupling: str = "spec"
    initial_state: np.ndarray = field(default_factory=lambda: THESIS_INITIAL_STATE.copy())
    name: str = "coupled"

    def __post_init__(self):
        if self.pc_coupling not in ("spec", "reference"):
            raise ParameterError(
                f"pc_coupling must be 'spec' or 'reference', got {self.pc_coupling!r}"
            )
        if int(self.n_elements) < 2:
            raise ParameterError(f"n_elements = {self.n_elements} must be at least 2")
        if not (self.theta > 0):
            raise ParameterError(
                f"theta = {self.theta} must be positive (normalized mouth resistance)"
            )

    def with_(self, **changes) -> CoupledModel:
        """Change model fields or glottis parameters by name (glottis names go to ``glottis``)."""
        own = {k: v for k, v in changes.items() if k in CoupledModel.__dataclass_fields__}
        rest = {k: v for k, v in changes.items() if k not in own}
        g = self.glottis.with_(**rest) if rest else self.glottis
        return replace(self, glottis=g, **own)

    @property
    def parameters(self) -> GlottisParameters:
        """Glottis parameters with the flow's lumped constants from the geometry (spec §2)."""
        lump = self.geometry.lumped(self.glottis.rho, self.glottis.mu)
        c_vt = lump["C_VT"] if self.C_VT is None else self.C_VT
        return self.glottis.with_(
            A_o=lump["A_o"], A_m=lump["A_m"], C_iner=lump["C_iner"], C_VT=c_vt
        )

    def system(self) -> TractSystem:
        return tract_system(
            self.geometry,
            self.n_elements,
            self.theta,
            self.glottis.rho,
            self.glottis.c,
            self.curved,
        )

    def pc_gain(self) -> float:
        """Factor on μ_1 so that c_p · (gain μ_1) is the force per the chosen convention."""
        if not self.feedback:
            return 0.0
        if self.pc_coupling == "spec":
            return 1.0
        p = self.parameters
        cp = p.H1 * (p.H0 - p.H1) * p.h / (4 * p.L)
        return REFERENCE_PC_GAIN * (REFERENCE_Y**2 * p.h / (2 * p.L)) / cp


def tract_inputs(system: TractSystem, dt: float) -> np.ndarray:
    """The tract input vector of the compiled coupled step (layout: :func:`tract_layout`).

    Holds 2M, K, R, the scalars (A(0), ρ, last element length), the LDLᵀ factors of the
    full-step left-hand matrix of (3.19) with D inverted (a full step needs no division;
    shortened steps refactorise inside the graph) and c = 2ρ/Δt of the carried variable
    σ = μ + c ξ (see :mod:`casvoice.engines.coupled`).
    """
    a = system.arrays
    lhs_d, lhs_o, _, _ = cn_matrices(dt, a)
    D, l = ldl_factor(lhs_d, lhs_o)
    g_fwd, g_bwd = block_gains(l, SOLVE_BLOCK)
    return np.concatenate([
        2 * a.m_diag, 2 * a.m_off, a.k_diag, a.k_off, a.r_diag,
        [a.a_inlet, a.rho, a.ds_last],
        1.0 / D, l, [2 * a.rho / dt], g_fwd, g_bwd,
    ])  # fmt: skip


# Block length of the full-step tridiagonal solve (see casvoice.engines.coupled._block_solve).
SOLVE_BLOCK = 4


def block_gains(l: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Products of −l over the blocks of the blocked LDLᵀ substitution (length n each).

    Forward, node i in the block based at j = b⌊(i−1)/b⌋: g_fwd[i] = Π_{k=j}^{i−1} (−l_k), so
    y_i = s_i + g_fwd[i] y_j with s the block's own sweep from zero. Backward, node i in the
    block topped by T (T ≡ n−1 mod b, T > i): g_bwd[i] = Π_{k=i}^{T−1} (−l_k).
    """
    n = len(l) + 1
    g_fwd, g_bwd = np.ones(n), np.ones(n)
    g_fwd[1:] = _blocked_cumprod(-np.asarray(l, float), b)
    g_bwd[:-1] = _blocked_cumprod(-np.asarray(l, float)[::-1], b)[::-1]
    return g_fwd, g_bwd


def _blocked_cumprod(a: np.ndarray, b: int) -> np.ndarray:
    """Cumulative products of ``a`` restarted every ``b`` entries."""
    m = len(a)
    pad = np.ones(-(-m // b) * b)
    pad[:m] = a
    return np.cumprod(pad.reshape(-1, b), axis=1).reshape(-1)[:m]


def tract_layout(n_nodes: int) -> dict[str, slice]:
    """Slices of :func:`tract_inputs` by name for N+1 = ``n_nodes`` nodes."""
    sizes = [("m2_diag", n_nodes), ("m2_off", n_nodes - 1), ("k_diag", n_nodes),
             ("k_off", n_nodes - 1), ("r_diag", n_nodes), ("scalars", 3), ("D_inv", n_nodes),
             ("l", n_nodes - 1), ("c_sigma", 1), ("g_fwd", n_nodes), ("g_bwd", n_nodes)]
    out, k = {}, 0
    for name, n in sizes:
        out[name] = slice(k, k + n)
        k += n
    out["size"] = k
    return out


def coupled_presets() -> dict[str, CoupledModel]:
    """``feedforward`` (oe tract, b = 0.1, no feedback) and ``feedback`` (b = 0.065), spec §8."""
    g = GlottisParameters()
    b065 = g.with_(b11=0.065, b12=0.065, b21=0.065, b22=0.065)
    return {
        "feedforward": CoupledModel(glottis=g, feedback=False, name="feedforward"),
        "feedback": CoupledModel(glottis=b065, feedback=True, name="feedback"),
    }
