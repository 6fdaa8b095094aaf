"""Periodic orbits of the coupled glottis + tract model and their Floquet multipliers
(issue 9 §4): a Poincaré map of the whole state, Newton's method, and the monodromy matrix
by AD through the located switches, with the tract's structure.

The section is the level Σ_L = {ΔW1 = L, rising} of :mod:`.level_section`: it exists whether
or not the glottis closes. On it the state is s = (x, ξ, μ): the 9 glottis states and the
tract's velocity potential (measured from its value at the glottis end: a uniform shift of
it is an exact symmetry, see :func:`section_layout`) and pressure at its N + 1 nodes (210
numbers at N = 100). The map
runs the accurate scheme's coupled step (:mod:`casvoice.engines.coupled`) from s (t = 0, open;
p_c held over the first step, which has no previous point to extrapolate from) to the next
upward crossing of ΔW1 = L, where a shortened step of the glottis (Illinois iterations on
sub-steps) and of the tract (the general TR-BDF2 step over the part of the step taken)
lands on the section, as the thesis scheme's switching steps do.

The monodromy ∂P/∂s is the product of the step Jacobians, propagated as a tangent matrix V
(one column per direction of s) and never assembled per step:

* the glottis block (11 carried numbers) depends on the tract only through μ_1 and the
  extrapolation's previous point; its Jacobian, 11 × the whole state, comes by AD from the
  same SX expressions the engine compiles (the plain step in the current mode, or the step
  with its located switch and saltation when the guard changes sign);
* the tract's full step is linear with constant matrices, y' = Ty + u₀v_o + u₁v_o', and the
  glottis reads only two of its rows: :class:`_LinearTract` gets those rows of the tangent
  by convolution and the rest from T^K once a period (the default); the reference steps
  all 210 tangent columns through the tract's formulas (for CN: V_ξ' = A⁻¹(2M V_σ +
  2ρR V_ξ + Δt ∂b̄/∂v (V_v + V_v')) − V_ξ, V_σ' = 2c V_ξ' − V_σ; TR-BDF2 is two such
  stages), with A's LDLᵀ factors computed once;
* the last, shortened step to the section is differentiated whole, by AD.

The step values are computed the same way, in NumPy, from the same formulas as the compiled
engine (equal to rounding; tests/test_coupled_orbits.py compares them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import glottis as G
from ..coupled_model import CoupledModel
from ..engines import accurate
from ..engines.api import simulate
from ..engines.compile import compile_function
from ..engines.coupled import P_LAYOUT, bind, state_layout
from ..engines.switch_step import split_switch_step, tract_arrays
from ..engines.tract_step import tract_layout
from ..errors import ParameterError
from ..layout import Layout
from ..parameters import STATE_NAMES
from ..tract.steps import FullStep, get_tract_method
from ._sampling import Buffered
from .orbits import OrbitMeasures
from .sections import LevelSection, Step, find_orbit, mid_level, run_pass

SCHEME = accurate.ACCURATE
_CACHE: dict = {}


def section_layout(n: int) -> Layout:
    """The coordinates s of a state on the section: x (9), ξ_k − ξ_0 at the nodes k = 1 … n−1
    and μ at the ``n`` nodes.

    ξ enters the step only through its differences (K annihilates constants and a uniform
    shift of ξ shifts σ = μ + cξ so that μ is unchanged): the shift is an exact symmetry, with
    multiplier 1, and ξ drifts by ∫μ dt/ρ... over a period wherever the mean pressure is not
    zero. So the section leaves it out, measuring ξ from its value at the glottis end."""
    return Layout(("x", STATE_NAMES), ("xi", n - 1), ("mu", n))


def coupling_columns(ZL: Layout) -> list[int]:
    """The entries of the coupled carried state that one glottis step reads: its own 11,
    ξ and σ at the glottis node (μ_1 = σ_1 − cξ_1, the supraglottal pressure) and the
    extrapolation's previous point (μ_1, t). :func:`_functions` checks it on the SX graph."""
    return [*range(SCHEME.z.size), ZL["xi"].start, ZL["sigma"].start, ZL["mu1_prev"],
            ZL["t_prev"]]


def _functions(n: int, method: str):
    """The SX pieces for ``n`` tract nodes, built once: the glottis step and its Jacobian
    w.r.t. the whole carried state (plain in each mode, and with the switch), and the
    shortened step onto the level (the tract by ``method``) with its Jacobian."""
    if (n, method) in _CACHE:
        return _CACHE[n, method]
    ZL = state_layout(SCHEME, n)
    QL = tract_layout(n)
    z = ca.SX.sym("z", ZL.size)
    ps = ca.SX.sym("p", P_LAYOUT.size)
    q = ca.SX.sym("q", QL.size)
    level = ca.SX.sym("L")
    P = G.unpack(ps[P_LAYOUT["params"]])
    dt = ps[P_LAYOUT["dt"]]
    c = 2 * P.rho / dt
    mu1 = z[ZL["sigma"]][0] - c * z[ZL["xi"]][0]
    p_c = SCHEME.coupled_pc(ps[P_LAYOUT["pc_gain"]], mu1, z, ZL)
    zg = z[: SCHEME.z.size]
    cols = coupling_columns(ZL)

    def jac(zn):
        """∂zn/∂z on the coupling columns, after checking that no other column is nonzero."""
        J = ca.jacobian(zn, z)
        used = set(J.sparsity().get_col())
        if not used <= set(cols):
            raise AssertionError(f"the glottis step depends on state entries {sorted(used - set(cols))}"
                                 " beyond the coupling columns")
        return ca.densify(J[:, cols])

    # each step with its Jacobian, and (for the maps without one) without: a third the cost.
    # These plain steps are ~99.5 % of a pass: compiled (seconds, once, then from the cache)
    # they run ~10x faster than interpreted. The switch and the landing, a few per pass, stay
    # interpreted: compiling them takes minutes (measured 71 s and 374 s).
    glottis, glottis_values = {}, {}
    for mode, name in ((G.OPEN, "open"), (G.CLOSED, "closed")):
        x_full, crossing = accurate.full_step(zg, P, dt, p_c, mode=mode)
        zn = ca.vertcat(x_full, zg[SCHEME.z["t"]] + dt, mode)
        glottis[mode] = Buffered(compile_function(ca.Function(
            f"coupled_glottis_{name}_{n}", [z, ps], [zn, crossing, jac(zn)],
            {"cse": True}))[0])
        glottis_values[mode] = Buffered(compile_function(ca.Function(
            f"coupled_glottis_{name}_values_{n}", [z, ps], [zn, crossing],
            {"cse": True}))[0])
    x_full, crossing = accurate.full_step(zg, P, dt, p_c)
    zn, y = accurate.finish_step(zg, x_full, crossing, P, dt, p_c)
    switching = Buffered(ca.Function(
        "coupled_glottis_switch", [z, ps], [zn, y[accurate.Y["t_switch"]], jac(zn)],
        {"cse": True}))
    switching_values = Buffered(ca.Function(
        "coupled_glottis_switch_values", [z, ps], [zn, y[accurate.Y["t_switch"]]],
        {"cse": True}))
    # the shortened step from z (open) onto ΔW1 = L
    x = zg[SCHEME.z["x"]]
    x_full = accurate.imex_step(x, G.OPEN, dt, p_c, P)
    tau, x_at = accurate.switch_point(x, x_full, G.OPEN, P, dt, p_c,
                                      guard=lambda X: G.openings(X, P)[0] - level)
    a = tract_arrays(q, QL)
    xi, sigma = z[ZL["xi"]], z[ZL["sigma"]]
    partial = get_tract_method(method).step
    xi_at, mu_at = partial(xi, sigma - c * xi, x[G.V_O], x_at[G.V_O], tau, a)
    s_at = ca.vertcat(x_at, xi_at, mu_at)
    cross = Buffered(ca.Function("coupled_level_point", [z, ps, q, level],
                                  [tau, s_at, ca.densify(ca.jacobian(s_at, z))],
                                  ["z", "p", "q", "L"], ["tau", "s", "ds_dz"], {"cse": True}))
    _CACHE[n, method] = (glottis, switching, cross, glottis_values, switching_values)
    return _CACHE[n, method]


def _split_functions(n: int, method: str, from_open: bool, leaky: bool):
    """The split switching step (:mod:`casvoice.engines.switch_step`) on the whole carried
    state, for one case (the mode before the switch, a chink or not): ``(values,
    with_jacobian)``, ``(z, p, q) -> z_next`` and ``-> (z_next, ∂z_next/∂z)`` (dense), built
    once, interpreted, as the other switch functions (a few steps a pass). The Jacobian's
    function is built without common-subexpression elimination: with it, 33 s to build
    (2.4 million instructions); without, 1.2 s (3.8 million, ~25 ms a call)."""
    key = ("split", n, method, from_open, leaky)
    if key in _CACHE:
        return _CACHE[key]
    ZL, QL = state_layout(SCHEME, n), tract_layout(n)
    z = ca.SX.sym("z", ZL.size)
    ps = ca.SX.sym("p", P_LAYOUT.size)
    q = ca.SX.sym("q", QL.size)
    z_next, _ = split_switch_step(z, ps, q, n, method, QL, from_open=from_open, leaky=leaky)
    values = Buffered(ca.Function("coupled_split_switch_values", [z, ps, q], [z_next]))
    jac = Buffered(ca.Function("coupled_split_switch", [z, ps, q],
                               [z_next, ca.densify(ca.jacobian(z_next, z))]))
    _CACHE[key] = (values, jac)
    return _CACHE[key]


#: The coupled map's treatments of a step with a switch of the glottis: ``"ramp"`` (the
#: default, the compiled engine's step: the tract over the whole step with v_o linear, so
#: the map follows the engine's runs exactly) and ``"split"``
#: (:mod:`casvoice.engines.switch_step`: the tract split at the switch, to compare: on set
#: 2's closing orbit its multipliers depend 7-10x less on the section; on set 1's
#: shallow-contact period-2 orbit more, see docs/continuation.md).
SWITCHINGS = ("ramp", "split")


@dataclass(frozen=True)
class DenseStep:
    """A step whose tangent is a dense matrix on the whole carried state (the split
    switching step): :class:`StructuredTangent` applies it between convolution segments."""

    J: np.ndarray


#: Steps of :meth:`_LinearTract.propagate`'s convolution taken together (its history read
#: once a block).
_BLOCK = 32
#: Rows E T^k Y_0 computed together (:meth:`_LinearTract._extend`).
_F_BLOCK = 32


class _LinearTract:
    """The structured monodromy: the tract's step is y' = T y + u0 v_o + u1 v_o' with
    constant T (:meth:`FullStep.linear`), and the glottis reads the tract only through the two
    rows r = E y (ξ and σ at the glottis node). So the tract rows of the tangent never need
    stepping: over K steps from the start tangent Y_0,

        r_k = E T^k Y_0 + Σ_{j<k} (E T^(k−1−j) u0) V_v,j + (E T^(k−1−j) u1) V_v,j+1,
        Y_K = T^K Y_0 + Σ_{j<K} T^(K−1−j) (u0 V_v,j + u1 V_v,j+1),

    with V_v,j the v_o row of the glottis tangent at step j. E T^k Y_0 and T^j u are
    computed once per section (and T^K once per period length), so a step costs a (11 × 15)
    product and a convolution of two rows, not tridiagonal solves with 210 right-hand
    sides: a map with its monodromy takes 0.05 s against 0.34 s stepping the tangent
    (the dense reference of tests/test_coupled_orbits.py; N = 100, feedback/oe).
    """

    def __init__(self, tract: FullStep):
        self.T, self.u0, self.u1 = tract.linear()
        n = self.T.shape[0] // 2
        self.rows = [0, n]  # ξ and σ at the glottis node, within y = (ξ, σ)
        self._W0, self._W1 = [self.u0], [self.u1]  # T^j u
        self._ET = [np.eye(self.T.shape[0])[self.rows]]  # E T^k, k = 0, 1, …
        self._Y0 = None
        self._F: list = []
        self._powers: dict[int, np.ndarray] = {}

    def _extend(self, K: int, Y0: np.ndarray) -> list:
        """E T^k Y_0 for k ≤ K: kept for the last Y_0 seen (a section's start tangent is
        the same at every map; a segment after a dense step starts anew)."""
        while len(self._W0) < K:
            self._W0.append(self.T @ self._W0[-1])
            self._W1.append(self.T @ self._W1[-1])
        while len(self._ET) < K + 1:  # the rows E T^k one by one (each needs the last)
            self._ET.append(self._ET[-1] @ self.T)
        if self._Y0 is None or not np.array_equal(self._Y0, Y0):
            self._Y0, self._F = Y0.copy(), []
        while len(self._F) < K + 1:
            # their products with Y_0 in one matrix product a block of rows (a third of a new
            # section's map, against two thirds as K products of two rows); whole blocks, so
            # that the values do not depend on the maps before (a resumed branch equals an
            # uninterrupted one to the bit)
            k0 = len(self._F)
            while len(self._ET) < k0 + _F_BLOCK:
                self._ET.append(self._ET[-1] @ self.T)
            F = np.concatenate(self._ET[k0 : k0 + _F_BLOCK]) @ Y0
            self._F.extend(F.reshape(_F_BLOCK, 2, -1))
        return self._F

    def power(self, K: int) -> np.ndarray:
        if K not in self._powers:
            if len(self._powers) > 16:  # segments between dense steps vary in length
                self._powers.clear()
            self._powers[K] = np.linalg.matrix_power(self.T, K)
        return self._powers[K]

    def propagate(self, V0: np.ndarray, jacs: list, ZL: Layout, c: float) -> np.ndarray:
        """The tangent after ``len(jacs)`` steps from ``V0``; ``jacs[k]`` is step k's glottis
        Jacobian on the :func:`coupling_columns`."""
        K, m = len(jacs), V0.shape[1]
        if K == 0:
            return V0.copy()
        gz = SCHEME.z.size
        tract = slice(ZL["xi"].start, ZL["sigma"].stop)
        carry = [ZL["mu1_prev"], ZL["t_prev"]]
        v_row, t_row = ZL["v_o"], ZL["t"]
        Y0 = V0[tract]
        F = self._extend(K, Y0)
        W0, W1 = np.array(self._W0[:K]), np.array(self._W1[:K])  # (K, 2n)
        H0, H1 = W0[:, self.rows], W1[:, self.rows]  # (K, 2): E T^j u
        # the two sums of r_k as one: r_k = F_k + Σ_{i ≤ k} D[k − i] V_v,i − H1[k] V_v,0,
        # with D[m] = H1[m] + H0[m − 1] (H0[−1] = 0)
        D = H1.copy()
        D[1:] += H0[:-1]
        Gv = np.empty((K + 1, m))
        Gv[0] = V0[v_row]
        # what step k's Jacobian reads: its glottis tangent, r_k, and the previous step's
        # carries (μ_1, t), updated in place as the steps go
        rows = np.empty((gz + 4, m))
        rows[:gz], rows[gz + 2 :] = V0[:gz], V0[carry]
        r = rows[gz : gz + 2]
        for k0 in range(0, K, _BLOCK):
            ks = np.arange(k0, min(k0 + _BLOCK, K))
            # F_k − H1[k] V_v,0 and the sums' part over the rows before the block, for all
            # its steps at once (the growing history read once a block, not once a step)
            base = np.asarray(F[k0 : ks[-1] + 1]) - H1[ks][:, :, None] * Gv[0]
            if k0:
                Dk = D[ks[:, None] - np.arange(k0)[None, :]]  # (b, k0, 2)
                base += np.einsum("bim,ij->bmj", Dk, Gv[:k0], optimize=True)
            for k in ks:
                np.add(base[k - k0], D[k - k0 :: -1].T @ Gv[k0 : k + 1], out=r)
                G_next = jacs[k] @ rows
                rows[gz + 2] = r[1] - c * r[0]  # this step's μ_1 and t: the next one's carries
                rows[gz + 3] = rows[t_row]
                rows[:gz] = G_next
                Gv[k + 1] = G_next[v_row]
        Gk, C = rows[:gz], rows[gz + 2 :]
        V = np.empty((ZL.size, m))
        V[:gz] = Gk
        V[tract] = self.power(K) @ Y0 + W0[::-1].T @ Gv[:K] + W1[::-1].T @ Gv[1:]
        V[carry] = C
        return V


@dataclass
class CoupledLevelMap:
    """One application of the coupled P_L: ``s1`` the state at the next crossing (section
    coordinates, :func:`section_layout`), ``period`` (s), ``jac`` = ∂s1/∂s0 (210 × 210 at
    N = 100), ``min_dW1`` and ``max_dW1`` the smallest (refined, :class:`SampledMinimum`)
    and largest (sampled) ΔW1 on the way (m), ``switches`` the mode switches.

    Of the k-th iterate P^k (:func:`compose_maps`; a period-k orbit is its fixed point):
    ``passes`` the k single maps, ``period`` their sum, ``jac`` their product, ``min_dW1``
    and ``max_dW1`` over all of them."""

    s1: np.ndarray
    period: float
    jac: np.ndarray | None
    min_dW1: float
    switches: int
    max_dW1: float = math.nan
    passes: tuple = ()

    @property
    def span_min(self) -> float:
        """The highest of the passes' minima of ΔW1 (m): every cycle falls to it, so a
        re-arm above it re-arms every cycle (min_dW1 for a single map)."""
        return max(p.min_dW1 for p in self.passes) if self.passes else self.min_dW1

    @property
    def span_max(self) -> float:
        """The lowest of the passes' maxima of ΔW1 (m): every cycle rises to it, so a
        level below it is crossed by every cycle (max_dW1 for a single map)."""
        return min(p.max_dW1 for p in self.passes) if self.passes else self.max_dW1


def compose_maps(maps) -> CoupledLevelMap:
    """P^k from its k passes (each from the last one's ``s1``), in order: ∂P^k/∂s by the
    chain rule (None if a pass has no Jacobian), the periods and switches summed, ΔW1's
    extremes over all passes; one pass is returned as it is."""
    maps = tuple(maps)
    if len(maps) == 1:
        return maps[0]
    jac = None
    if all(m.jac is not None for m in maps):
        jac = maps[0].jac
        for m in maps[1:]:
            jac = m.jac @ jac
    return CoupledLevelMap(maps[-1].s1, float(sum(m.period for m in maps)), jac,
                           float(min(m.min_dW1 for m in maps)),
                           int(sum(m.switches for m in maps)),
                           float(max(m.max_dW1 for m in maps)), maps)


def cycle_extremes(d, level: float) -> tuple[float, float]:
    """(the highest per-cycle minimum, the lowest per-cycle maximum) of the samples ``d`` of
    ΔW1 (m), a cycle running from one upward crossing of ``level`` to the next: where a
    period-k orbit's section must lie so that every cycle crosses it and re-arms. The whole
    range where ``d`` crosses ``level`` upward fewer than twice."""
    d = np.asarray(d, float)
    up = np.flatnonzero((d[:-1] < level) & (d[1:] >= level)) + 1
    if len(up) < 3:
        return float(d.min()), float(d.max())
    mins = np.minimum.reduceat(d[up[0]:up[-1]], up[:-1] - up[0])
    maxs = np.maximum.reduceat(d[up[0]:up[-1]], up[:-1] - up[0])
    return float(mins.max()), float(maxs.min())


class CoupledSection:
    """The Poincaré map of a coupled model on Σ_L, for one model, level and step.

    model : a :class:`~casvoice.coupled_model.CoupledModel` (feedback or not); level : L (m), above
    ε; dt : the accurate scheme's step (s); rearm : the crossing counts only after ΔW1 has
    fallen below this (m; default L): the tract adds ripple to ΔW1, and a ripple that dips
    just below L and rises again must not end the period (it would give a "period" of a
    fraction of the true one); tract_method : the tract step (default the accurate
    scheme's, TR-BDF2; ``"cn"`` to compare, as ``benchmarks/tract_step_multipliers.py`` does);
    switching : the step with a switch of the glottis (:data:`SWITCHINGS`): ``"ramp"`` (the
    default, the compiled engine's) or ``"split"`` (:mod:`casvoice.engines.switch_step`).
    """

    def __init__(self, model: CoupledModel, level: float, dt: float = 2e-5,
                 rearm: float | None = None, tract_method: str = SCHEME.tract_method,
                 switching: str = "ramp"):
        if not isinstance(model, CoupledModel):
            raise ParameterError(f"needs a CoupledModel, got {type(model).__name__}")
        if switching not in SWITCHINGS:
            raise ParameterError(f"switching = {switching!r}: choose one of "
                                 f"{', '.join(SWITCHINGS)}")
        self.switching = switching
        self.model = model
        self.params = model.parameters.validated()
        self.section = LevelSection(float(level), None if rearm is None else float(rearm))
        self.section.check(self.params)
        self.level, self.rearm, self.dt = self.section.level, self.section.threshold, float(dt)
        self.run = bind(model, dt, tract_method)  # what the engine's run of it reads
        self.system, self.n, self.p, self.q = self.run.system, self.run.n, self.run.p, self.run.q
        self.ZL = state_layout(SCHEME, self.n)
        self.SL = section_layout(self.n)
        self.tract = FullStep(self.system.arrays, dt, tract_method)
        self.linear = _LinearTract(self.tract)
        (self._glottis, self._switching, self.cross, self._glottis_values,
         self._switching_values) = _functions(self.n, tract_method)
        self._split = None
        if switching == "split":
            leaky = bool(G.is_leaky(self.params))
            self._split = {mode: _split_functions(self.n, tract_method, mode == G.OPEN, leaky)
                           for mode in (G.OPEN, G.CLOSED)}
        self._cols = coupling_columns(self.ZL)
        self._y = slice(self.ZL["xi"].start, self.ZL["sigma"].stop)

    # ---- coordinates ------------------------------------------------------------------
    def carried(self, s) -> np.ndarray:
        """The carried state of a run that starts on the section at s (t = 0, open, p_c held
        over the first step)."""
        ZL, SL, c = self.ZL, self.SL, self.tract.c
        z = np.zeros(ZL.size)
        z[ZL["x"]] = s[SL["x"]]
        z[ZL["mode"]] = G.OPEN
        xi, mu = np.concatenate([[0.0], s[SL["xi"]]]), s[SL["mu"]]
        z[ZL["xi"]] = xi
        z[ZL["sigma"]] = mu + c * xi
        z[ZL["mu1_prev"]] = mu[0]
        z[ZL["t_prev"]] = -1.0  # any earlier time: the slope (μ1 − μ1_prev)/(t − t_prev) is 0
        return z

    def carried_jacobian(self) -> np.ndarray:
        """∂z/∂s of :meth:`carried` (constant)."""
        ZL, SL, c = self.ZL, self.SL, self.tract.c
        J = np.zeros((ZL.size, SL.size))
        xs, xz = SL["x"], ZL["x"]
        J[xz, xs] = np.eye(9)
        k = np.arange(1, self.n)  # ξ_0 = 0: the gauge
        i_xi, i_mu = k - 1 + SL["xi"].start, np.arange(self.n) + SL["mu"].start
        J[k + ZL["xi"].start, i_xi] = 1.0
        J[np.arange(self.n) + ZL["sigma"].start, i_mu] = 1.0
        J[k + ZL["sigma"].start, i_xi] = c
        J[ZL["mu1_prev"], i_mu[0]] = 1.0
        return J

    def _gauge(self):
        """(x, ξ, μ) at the section → s: ξ measured from ξ_0 (a constant matrix)."""
        n, SL = self.n, self.SL
        full = Layout(("x", STATE_NAMES), ("xi", n), ("mu", n))  # what the crossing returns
        T = np.zeros((SL.size, full.size))
        T[SL["x"], full["x"]] = np.eye(G.N_STATE)
        xi = np.arange(full.size)[full["xi"]]
        T[SL["xi"], xi[1:]] = np.eye(n - 1)
        T[SL["xi"], xi[0]] = -1.0
        T[SL["mu"], full["mu"]] = np.eye(n)
        return T

    # ---- the map ------------------------------------------------------------------------
    def _glottis_step(self, z, jacobian: bool = True, switch: bool = True):
        """(zg', J on the coupling columns or None, switched) of the glottis step from ``z``
        (with ``switch`` False, a step that switches returns (None, None, True): the caller
        takes it whole)."""
        mode = G.OPEN if z[self.ZL["mode"]] > 0.5 else G.CLOSED
        if not jacobian:
            zg, crossed = self._glottis_values[mode](z, self.p)
            switched = bool(crossed.item())
            if switched:
                if not switch:
                    return None, None, True
                zg, _ = self._switching_values(z, self.p)
            return zg.ravel(), None, switched
        zg, crossed, Jr = self._glottis[mode](z, self.p)
        switched = bool(crossed.item())
        if switched:
            if not switch:
                return None, None, True
            zg, _, Jr = self._switching(z, self.p)
        return zg.ravel(), Jr, switched

    def _carry_values(self, z, z_next):
        ZL = self.ZL
        z_next[ZL["mu1_prev"]] = z[ZL["sigma"].start] - self.tract.c * z[ZL["xi"].start]
        z_next[ZL["t_prev"]] = z[ZL["t"]]  # this step's (μ_1, t): the next one's previous

    def reference_step(self, z, V=None):
        """One coupled step from ``z`` (the tract by the engine's formulas) and, with ``V``
        (a tangent matrix), its image, stepped densely. Returns (z', V', switched). The
        reference for the map's faster paths (the tests step the dense tangent with it); a
        split switching step is taken whole, its Jacobian by AD."""
        ZL, g = self.ZL, SCHEME.z.size
        zg, Jr, switched = self._glottis_step(z, switch=self._split is None)
        if zg is None:
            z_next, J = self._split_step(z)[1](z, self.p, self.q)
            return z_next.ravel(), None if V is None else J @ V, True
        xi, sigma = z[ZL["xi"]], z[ZL["sigma"]]
        v_old, v_new = z[ZL["v_o"]], zg[SCHEME.z["v_o"]]
        xi_n, sigma_n = self.tract.step(xi[:, None], sigma[:, None], np.array([v_old]),
                                        np.array([v_new]))
        z_next = np.empty(ZL.size)
        z_next[:g] = zg
        z_next[ZL["xi"]] = xi_n[:, 0]
        z_next[ZL["sigma"]] = sigma_n[:, 0]
        self._carry_values(z, z_next)
        if V is None:
            return z_next, None, switched
        Vg = np.asarray(Jr) @ V[self._cols]
        Vxi, Vsig = self.tract.step(V[ZL["xi"]], V[ZL["sigma"]], V[ZL["v_o"]],
                                    Vg[SCHEME.z["v_o"]])
        V_next = np.empty_like(V)
        V_next[:g] = Vg
        V_next[ZL["xi"]] = Vxi
        V_next[ZL["sigma"]] = Vsig
        self._carry_values(V, V_next)
        return z_next, V_next, switched

    def _split_step(self, z):
        """The split switching step's functions for the mode at ``z``."""
        return self._split[G.OPEN if z[self.ZL["mode"]] > 0.5 else G.CLOSED]

    # ---- the stepper of :func:`~.sections.run_pass` -------------------------------------
    def time(self, z) -> float:
        return float(z[self.ZL["t"]])

    def dW1(self, z) -> float:
        ZL = self.ZL
        return float(G.narrow_opening(z[ZL["w11"]], z[ZL["w21"]], self.params.g))

    def open_after(self, step: Step) -> bool:
        return bool(step.z[self.ZL["mode"]] > 0.5)

    def step(self, z, jacobian: bool = True) -> Step:
        """The step's value with the tract as y' = T y + u0 v_o + u1 v_o' (equal to
        :meth:`reference_step` to rounding), and, with ``jacobian``, the glottis Jacobian on
        the coupling columns for :class:`_LinearTract`."""
        zg, Jr, switched = self._glottis_step(z, jacobian, switch=self._split is None)
        if zg is None:  # a split switching step, whole
            values, with_jacobian = self._split_step(z)
            if not jacobian:
                return Step(values(z, self.p, self.q)[0].ravel(), True)
            z_next, J = with_jacobian(z, self.p, self.q)
            return Step(z_next.ravel(), True, jac=DenseStep(J))
        lin, ZL = self.linear, self.ZL
        z_next = np.empty(ZL.size)
        z_next[: SCHEME.z.size] = zg
        z_next[self._y] = lin.T @ z[self._y] + lin.u0 * z[ZL["v_o"]] + lin.u1 * zg[ZL["v_o"]]
        self._carry_values(z, z_next)
        return Step(z_next, switched, jac=None if Jr is None else np.asarray(Jr))

    def land(self, section, z) -> dict:
        """The shortened step from ``z`` onto the level: ``tau`` (s), ``s`` the state there in
        section coordinates and ``ds_dz`` its Jacobian w.r.t. the carried state."""
        out = self.cross.named(z, self.p, self.q, section.level)
        T = self._gauge()
        return {"tau": out["tau"], "s": T @ out["s"].ravel(), "ds_dz": T @ out["ds_dz"]}

    # ---- the map ------------------------------------------------------------------------
    def run_to_level(self, z, V=None, max_period: float = 0.05, require_below: bool = True,
                     tangent=None) -> CoupledLevelMap:
        """Step from ``z`` to the next upward crossing of ΔW1 = L (after ΔW1 fell below the
        re-arm, with ``require_below``); returns a :class:`CoupledLevelMap` (``jac`` =
        ∂s_at/∂(start) with ``V``, the start's tangent, else None). The tangent is the
        structured one (:class:`StructuredTangent`) unless another ``tangent`` object is
        given (one with ``push(z, step)`` and ``matrix()``, e.g. a test's dense reference)."""
        if tangent is None and V is not None:
            tangent = StructuredTangent(self, V)
        ps = run_pass(self.section, self, z, tangent=tangent,
                      max_period=max_period, armed=not require_below)
        J = None if tangent is None else ps.landing["ds_dz"] @ tangent.matrix()
        return CoupledLevelMap(ps.landing["s"], ps.period, J, ps.min_dW1, ps.switches,
                               ps.max_dW1)

    def map(self, s, jacobian: bool = True) -> CoupledLevelMap:
        """P_L(s) and, with ``jacobian``, ∂P/∂s (the structured monodromy)."""
        V = self.carried_jacobian() if jacobian else None
        return self.run_to_level(self.carried(np.asarray(s, float)), V)


class StructuredTangent:
    """The structured monodromy's tangent (:class:`_LinearTract`): the glottis Jacobian of
    each step is kept, and the tangent is assembled once, at the crossing."""

    def __init__(self, section: CoupledSection, V0):
        self.sec, self.V0, self.jacs = section, V0, []

    def push(self, z, step: Step) -> None:
        self.jacs.append(step.jac)

    def matrix(self, steps: int | None = None) -> np.ndarray:
        """The tangent after the first ``steps`` steps (default all: at the start of the
        crossing step): the convolution over the runs of plain steps, each
        :class:`DenseStep` (a split switch) applied between them."""
        sec = self.sec
        V, run = self.V0, []
        for j in self.jacs[:steps]:
            if isinstance(j, DenseStep):
                V = j.J @ sec.linear.propagate(V, run, sec.ZL, sec.tract.c)
                run = []
            else:
                run.append(j)
        return sec.linear.propagate(V, run, sec.ZL, sec.tract.c)


@dataclass
class CoupledOrbit(OrbitMeasures):
    """A periodic orbit of the coupled model through Σ_L.

    s0 : the state on the section (x, ξ, μ); period (s); multipliers : the Floquet
    multipliers by descending modulus (one ≈ 0: the flow direction); residual : |P(s) − s|
    relative to |s|; iterations : Newton steps; min_dW1 (m) and closes: whether ΔW1 reaches ε.
    """

    s0: np.ndarray
    period: float
    multipliers: np.ndarray
    monodromy: np.ndarray
    residual: float
    iterations: int
    min_dW1: float
    closes: bool
    level: float
    section: CoupledSection



def coupled_orbit(model: CoupledModel, *, level: float | None = None, dt: float = 2e-5,
                  settle: float = 0.4, guess=None, tol: float = 1e-11,
                  max_iter: int = 15, returns: int = 1,
                  switching: str = "ramp") -> CoupledOrbit:
    """The periodic orbit of ``model`` by Newton's method on its Poincaré map on Σ_L.

    Without ``guess`` (section coordinates) the start is the end of a ``settle`` s simulation
    (accurate scheme), run on to the section; ``level`` defaults to the mid-range of ΔW1 in
    the second half of that simulation, and the crossing re-arms halfway between the level
    and the lowest ΔW1 seen there (or ε, where the glottis closes).

    returns : k, the orbit's crossings of the section a period: a period-k orbit (e.g. set
        1's large and small cycle in turn) is a fixed point of P^k (:func:`compose_maps`;
        its ``period`` the whole orbit's, its multipliers P^k's). The level then lies
        midway in the band every cycle spans and the re-arm halfway between it and the
        shallowest cycle's minimum (:func:`cycle_extremes`), so that each cycle is one
        crossing.
    switching : the map's step with a switch (:data:`SWITCHINGS`; :class:`CoupledSection`)
    """
    if int(returns) < 1:
        raise ParameterError(f"returns = {returns} must be a whole number of at least 1")
    returns = int(returns)
    sim = simulate(model, duration=settle, dt=dt, scheme="accurate")
    d = sim.dW1[sim.t >= settle / 2]
    low = float(d.min())
    if returns > 1:
        low, high = cycle_extremes(d, mid_level(d) if level is None else level)
        if level is None:
            level = mid_level([low, high])
    elif level is None:
        level = mid_level(d)
    # re-armed halfway between the level and the lowest ΔW1, or ε where the folds close: well
    # clear of the tract's ripple, and not inside the contact, whose depth changes along a
    # branch (a re-arm deeper than the next orbit's contact would skip its crossing and
    # return a two-period "orbit")
    eps = model.parameters.eps
    sec = CoupledSection(model, level, dt, rearm=0.5 * (level + max(low, eps)),
                         switching=switching)
    if guess is None:
        z = sim.final_state.z.copy()
        s = sec.run_to_level(z, require_below=True).s1
    else:
        s = np.asarray(guess, float)

    def map_fn(s):
        passes = [sec.map(s)]
        for _ in range(returns - 1):
            passes.append(sec.map(passes[-1].s1))
        m = compose_maps(passes)
        return m.s1, m.jac, m

    what = "the coupled model's periodic orbit" + (f" (period-{returns})" if returns > 1
                                                  else "")
    fix = find_orbit(map_fn, s, tol=tol, max_iter=max_iter, what=what)
    m = fix.value
    return CoupledOrbit(fix.x, m.period, fix.multipliers, m.jac, fix.residual, fix.iterations,
                        m.min_dW1, bool(m.min_dW1 <= sec.params.eps), level, sec)
