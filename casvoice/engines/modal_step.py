"""The accurate coupled step with the tract in its eigenbasis (:mod:`casvoice.tract.modal`):
what the accurate scheme's long simulations compile (:func:`.coupled.use_modal`).

The nodal TR-BDF2 step (:mod:`.tract_step`) spends its time in two tridiagonal products and
two LDLᵀ substitutions a step, whose recursions wait node after node. In the tract's real
eigenbasis the same full step is one 2 × 2 update per block, z̃' = T z̃ + H v₁ on the carried
z̃ = z + G v_o (the shift G = T⁻¹P₀ takes the step's start value v₀ out), all independent,
and the readings the step outputs: with the basis normalised
(:meth:`~casvoice.tract.modal.ModalBasis.normalised`) μ_1 (the glottis' supraglottal
pressure) and the mouth velocity are plain sums of the blocks' z₁ and z₂, the mouth
pressure μ_{N+1} a row of the basis. A shortened switching step (h < Δt) evaluates the
blocks' TR-BDF2 stages for its h (:func:`~casvoice.tract.modal.block_step`), behind the same
conditional as the nodal engine's.

The carried state of this step (:func:`modal_state_layout`) has the glottis part and the
carries of the nodal one (:func:`.coupled.state_layout`), with the tract as its shifted
modal coordinates and μ_1 carried beside them (the glottis reads it at every step). It stays
inside a run: :func:`to_modal` and :func:`to_nodal` convert at the run's ends, so the
snapshots, the final state and everything built on them (orbits, tangent runs, resumed runs)
see the nodal state; a run equals the nodal engine's to 2e-11 over its first 2000 steps and
to 1.4e-10 over 4000 with 19 switches, where an oscillator's phase carries the rounding
forward (``tests/test_tract_modal.py``).
"""

from __future__ import annotations

import collections
import functools

import casadi as ca
import numpy as np

from ..layout import Layout
from ..tract.fem import TractSystem, mouth_velocity
from ..tract.modal import ModalBasis, block_step, modal_basis
from .scheme import STEP_OUTPUTS, Scheme
from .sx import data_inputs

__all__ = ["modal_inputs", "modal_layout", "modal_pieces", "modal_state_layout", "to_modal",
           "to_nodal"]

_BLOCK = ("T11", "T12", "T21", "T22", "H1", "H2", "G1", "G2",
          "A11", "A12", "A21", "A22", "b1", "b2")
#: the last block's readings (the real pair, not normalised): μ_1 on (z₁, z₂), v_mouth on them
_TAIL = ("mu1_1", "mu1_2", "vm_1", "vm_2")
#: (row · G) of the three readings μ_1, μ_{N+1}, v_mouth (the carried state's shift)
_ROW_G = ("g_mu1", "g_mouth", "g_vm")


@functools.lru_cache(maxsize=32)  # read at every conversion of a tangent run
def modal_state_layout(scheme: Scheme, n: int) -> Layout:
    """The modal step's carried state: the glottis', the tract's 2n modal coordinates (block
    b at 2b, 2b + 1), μ_1 (Pa) and the scheme's coupled carries."""
    return scheme.z.then(("modes", 2 * n), "mu1", *scheme.coupled_carry)


@functools.lru_cache(maxsize=32)  # read at every conversion of a tangent run
def modal_layout(n: int) -> Layout:
    """The modal step's tract inputs: per block (n of them) the full step's T, H = P₁ + G and
    the shift G (:func:`to_modal`), the block A_b and β for shortened steps; the mouth
    pressure's row of Q (2n), the last block's readings of μ_1 and v_mouth, and the three
    readings of G."""
    return Layout(*((name, n) for name in _BLOCK), ("row_mouth", 2 * n), *_TAIL, *_ROW_G)


#: Bases kept by the tract's arrays (:func:`basis`): a map's row of one geometry builds a
#: new system at every point, and the basis (24-39 ms) is worth keeping across them.
_BASES: collections.OrderedDict = collections.OrderedDict()
_BASES_KEPT = 64  # ~0.7 MB each at N = 100


def basis(system: TractSystem) -> ModalBasis:
    """The tract's :class:`~casvoice.tract.modal.ModalBasis`, normalised on μ_1 and the mouth
    velocity (:meth:`~casvoice.tract.modal.ModalBasis.normalised`), computed once per system
    and kept for the last :data:`_BASES_KEPT` tracts by their arrays, so that another system
    of the same geometry finds it. ParameterError where the tract has no usable basis (the
    nodal step then runs)."""
    cached = getattr(system, "_modal_basis", None)
    if cached is None:
        key = system.fingerprint()
        cached = _BASES.get(key)
        if cached is None:
            raw = modal_basis(system.arrays)
            cached = raw.normalised(np.vstack(_readings(raw.Q, system)[::2]))
            _BASES[key] = cached
            while len(_BASES) > _BASES_KEPT:
                _BASES.popitem(last=False)
        _BASES.move_to_end(key)
        # kept on the (frozen) system itself, as a cached_property would: not a field, so
        # invisible to its equality and repr, and gone with it
        object.__setattr__(system, "_modal_basis", cached)
    return cached


def _readings(Q: np.ndarray, system: TractSystem):
    """The rows of y = Q z that give μ_1, μ_{N+1} (Pa) and v_mouth (m/s), y = (ξ, μ)."""
    n = system.n_elements + 1
    return (Q[n], Q[2 * n - 1],
            mouth_velocity(Q[n - 2], Q[n - 1], float(system.arrays.ds_last)))


def modal_inputs(system: TractSystem, dt: float) -> np.ndarray:
    """The modal step's tract input vector (:func:`modal_layout`) for ``system`` and Δt (s)."""
    mb = basis(system)
    f = mb.full(dt)
    # the shift G = T⁻¹P₀ per block (2 × 2, T invertible: |R(Δtλ)| > 0)
    det = f.T[0] * f.T[3] - f.T[1] * f.T[2]
    G1 = (f.T[3] * f.P0[0] - f.T[1] * f.P0[1]) / det
    G2 = (f.T[0] * f.P0[1] - f.T[2] * f.P0[0]) / det
    r_mu1, r_mouth, r_vm = _readings(mb.Q, system)
    g = np.empty(2 * mb.n)
    g[0::2], g[1::2] = G1, G2
    values = dict(zip(_BLOCK, (*f.T, f.P1[0] + G1, f.P1[1] + G2, G1, G2, *mb.A, *mb.beta)))
    tail = dict(zip(_TAIL, (*r_mu1[-2:], *r_vm[-2:])))
    return modal_layout(mb.n).pack(**values, row_mouth=r_mouth, **tail,
                                   **dict(zip(_ROW_G, (r @ g for r in (r_mu1, r_mouth, r_vm)))))


def _shift(qm: np.ndarray, n: int) -> np.ndarray:
    """G (2n, block-interleaved) of the modal inputs ``qm``: the carried z̃ = z + G v_o."""
    L = modal_layout(n)
    g = np.empty(2 * n)
    g[0::2], g[1::2] = qm[L["G1"]], qm[L["G2"]]
    return g


def to_modal(z: np.ndarray, ZL: Layout, scheme: Scheme, system: TractSystem, dt: float,
             rho: float, qm: np.ndarray) -> np.ndarray:
    """The modal carried state of a nodal one (:func:`.coupled.state_layout`, σ = μ + (2ρ/Δt)ξ);
    ``qm`` the modal inputs (:func:`modal_inputs`) of ``system`` and ``dt`` (s)."""
    ML = modal_state_layout(scheme, system.n_elements + 1)
    xi = z[ZL["xi"]]
    mu = z[ZL["sigma"]] - 2 * rho / dt * xi
    out = np.empty(ML.size)
    out[: scheme.z.size] = z[: scheme.z.size]
    shift = _shift(qm, system.n_elements + 1)
    out[ML["modes"]] = basis(system).to_modal(xi, mu) + shift * z[ZL["v_o"]]
    out[ML["mu1"]] = mu[0]
    for name in scheme.coupled_carry:
        out[ML[name]] = z[ZL[name]]
    return out


def to_nodal(zm: np.ndarray, ZL: Layout, scheme: Scheme, system: TractSystem, dt: float,
             rho: float, qm: np.ndarray) -> np.ndarray:
    """The nodal carried state(s) of modal ones (a vector, or one column each)."""
    ML = modal_state_layout(scheme, system.n_elements + 1)
    zm = np.asarray(zm, float)
    g = _shift(qm, system.n_elements + 1).reshape(-1, *([1] * (zm.ndim - 1)))
    xi, mu = basis(system).to_nodal(zm[ML["modes"]] - g * zm[ML["v_o"]])
    out = np.empty((ZL.size, *zm.shape[1:]))
    out[: scheme.z.size] = zm[: scheme.z.size]
    out[ZL["xi"]] = xi
    out[ZL["sigma"]] = mu + 2 * rho / dt * xi
    for name in scheme.coupled_carry:
        out[ZL[name]] = zm[ML[name]]
    return out


def _tree_sum(terms):
    """Σ terms as a balanced tree: a dependency chain log₂(n) long, not n."""
    terms = list(terms)
    while len(terms) > 1:
        terms = [terms[i] + terms[i + 1] if i + 1 < len(terms) else terms[i]
                 for i in range(0, len(terms), 2)]
    return terms[0]


def modal_pieces(scheme: Scheme, n: int) -> tuple[ca.Function, ca.Function]:
    """(tract_full, tract_short), each ``(z, zg_next, y, q) -> (z_next, y_out)`` on the modal
    state (:func:`modal_state_layout`) and inputs (:func:`modal_layout`), with the nodal
    pieces' outputs (:data:`.coupled.Y`)."""
    ML, QL = modal_state_layout(scheme, n), modal_layout(n)
    z = ca.SX.sym("z", ML.size)
    zgn = ca.SX.sym("zg_next", scheme.z.size)
    yg = ca.SX.sym("y", STEP_OUTPUTS.size)
    q = ca.SX.sym("q", QL.size)
    h = yg[STEP_OUTPUTS["t"]] - z[ML["t"]]  # the step actually taken
    v0, v1 = z[ML["v_o"]], zgn[scheme.z["v_o"]]
    modes = z[ML["modes"]]
    z1 = [modes[2 * b] for b in range(n)]
    z2 = [modes[2 * b + 1] for b in range(n)]

    def col(name):
        s = QL[name]
        return [q[i] for i in range(s.start, s.stop)]

    carry = scheme.coupled_carry_next(z[ML["mu1"]], z, ML)
    G1, G2 = col("G1"), col("G2")
    outs = []
    for full in (False, True):
        if full:
            # z̃' = T z̃ + H v₁ on the carried z̃ = z + G v_o (G = T⁻¹P₀ removes v₀'s term)
            T11, T12, T21, T22 = (col(k) for k in ("T11", "T12", "T21", "T22"))
            H1, H2 = col("H1"), col("H2")
            n1 = [T11[b] * z1[b] + T12[b] * z2[b] + H1[b] * v1 for b in range(n)]
            n2 = [T21[b] * z1[b] + T22[b] * z2[b] + H2[b] * v1 for b in range(n)]
        else:
            A = [ca.vertcat(*col(k)) for k in ("A11", "A12", "A21", "A22")]
            beta = [ca.vertcat(*col(k)) for k in ("b1", "b2")]
            g1, g2 = ca.vertcat(*G1), ca.vertcat(*G2)
            m1, m2 = block_step(A, beta, (ca.vertcat(*z1) - g1 * v0, ca.vertcat(*z2) - g2 * v0),
                                v0, v1, h)
            m1, m2 = m1 + g1 * v1, m2 + g2 * v1
            n1, n2 = [m1[b] for b in range(n)], [m2[b] for b in range(n)]
        new = [x for pair in zip(n1, n2) for x in pair]
        # the readings of z' = z̃' − G v₁: the normalised blocks' z₁ sum to μ_1, their z₂ to
        # v_mouth; the last block and the mouth pressure through their rows of Q
        mu1 = (_tree_sum(n1[:-1]) + q[QL["mu1_1"]] * n1[-1] + q[QL["mu1_2"]] * n2[-1]
               - q[QL["g_mu1"]] * v1)
        vm = (_tree_sum(n2[:-1]) + q[QL["vm_1"]] * n1[-1] + q[QL["vm_2"]] * n2[-1]
              - q[QL["g_vm"]] * v1)
        mouth = (_tree_sum(r * x for r, x in zip(col("row_mouth"), new))
                 - q[QL["g_mouth"]] * v1)
        outs.append(ca.Function(
            f"modal_tract_{'full' if full else 'short'}", [z, zgn, yg, q],
            [ca.vertcat(zgn, *new, mu1, *carry), ca.vertcat(yg, mu1, mouth, vm)],
            data_inputs(4, (3,))))
    return outs[1], outs[0]
