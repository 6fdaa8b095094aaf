"""Inverse stiffness problem (2.23): spring constants of a fold from two natural frequencies.

Given targets ``f1 < f2`` (Hz) and the spring offset ``l = l_ratio · L``, find ``(k1, k2)``
(N/m) with ``r(2πi f1) = r(2πi f2) = 0``, ``r(s) = det(s² M + K)`` (spec §1). The closed form
of :mod:`derivations.stiffness` (two branches, real iff a discriminant is ≥ 0) gives the
initial guess; CasADi's Newton rootfinder, built on the generated ``M``, ``K`` of (2.5) with
SX symbols, polishes it; the natural frequencies are then recomputed independently by
``scipy.linalg.eigh``.

Branches. ``"thesis"`` is the branch with the smaller ``k1`` (the spring at ``L/2 + l``, near
the narrow end): at 100 / 105 Hz, ``l = 0.35 L`` it gives ``k = (124.59, 68.86) N/m``, the
published ``124 / 69``. ``"other"`` gives ``(136.46, 62.87) N/m`` there, with the same
natural frequencies but different mode shapes. The two merge where the discriminant is zero.
"""

from __future__ import annotations

import functools
import math
import numbers
import warnings
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from .._generated import mechanics as _mech
from .._generated import stiffness as _stiff
from ..errors import CasvoiceError, NoRealSolutionError, ParameterError
from ..glottis import fold_matrices, natural_frequencies  # noqa: F401  (re-exported)
from ..parameters import GlottisParameters

BRANCHES = ("thesis", "other")

# Newton stops when the dimensionless residual r(λ_j)/(λ_j² det M) is below this.
NEWTON_ABSTOL = 1e-14
NEWTON_MAX_ITER = 30


# ---------------------------------------------------------------------------------------
# fold data
def fold_masses(params: GlottisParameters, fold: int) -> tuple[float, float, float]:
    """(m_j1, m_j2, m_j3) (kg) of fold ``j = fold`` (1 lower, 2 upper)."""
    if fold == 1:
        return params.m11, params.m12, params.m13
    if fold == 2:
        return params.m21, params.m22, params.m23
    raise ParameterError(f"fold = {fold!r} is not a fold index: use 1 (lower) or 2 (upper)")


def fold_stiffnesses(params: GlottisParameters, fold: int) -> tuple[float, float]:
    """(k_j1, k_j2) (N/m) of fold ``j = fold``."""
    if fold == 1:
        return params.k11, params.k12
    if fold == 2:
        return params.k21, params.k22
    raise ParameterError(f"fold = {fold!r} is not a fold index: use 1 (lower) or 2 (upper)")


# ---------------------------------------------------------------------------------------
# existence (closed form from derivations/stiffness.py)
@dataclass(frozen=True)
class AdmissibleRanges:
    """Where (2.23) has real solutions, for one fold's masses.

    Attributes
    ----------
    ratio : float
        The target ratio ``f2/f1``.
    l_ratio : float
        The spring offset ``l/L`` asked for.
    margin : float
        ``1 − G(l/L)/(f2/f1 + f1/f2)²`` (dimensionless); real solutions iff ``≥ 0``.
    l_ratio_range : (float, float)
        Admissible ``l/L`` for this ``f2/f1`` (within the physical ``(0, 1/2)``).
    min_ratio : float
        Smallest admissible ``f2/f1`` at this ``l/L``.
    optimal_l_ratio : float
        ``l/L`` at which every ``f2/f1 > 1`` is admissible.
    """

    ratio: float
    l_ratio: float
    margin: float
    l_ratio_range: tuple[float, float]
    min_ratio: float
    optimal_l_ratio: float

    @property
    def exists(self) -> bool:
        return self.margin >= 0.0

    def describe(self) -> str:
        lo, hi = self.l_ratio_range
        return (
            f"for f2/f1 = {self.ratio:.6g} the spring offset must satisfy "
            f"{lo:.6g} <= l/L <= {hi:.6g}; at l/L = {self.l_ratio:.6g} the targets need "
            f"f2/f1 >= {self.min_ratio:.6g} (every f2/f1 > 1 works at "
            f"l/L = {self.optimal_l_ratio:.6g})"
        )


def _check_targets(f1: float, f2: float, l_ratio: float) -> None:
    for name, v in (("f1", f1), ("f2", f2)):
        if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
            raise ParameterError(f"target frequency {name} = {v!r} Hz must be a positive number")
    if not f1 < f2:
        raise ParameterError(
            f"target frequencies must satisfy f1 < f2 (got f1 = {f1:g} Hz, f2 = {f2:g} Hz); "
            "swap them, or separate them if they are equal"
        )
    if not (isinstance(l_ratio, numbers.Real) and 0 < l_ratio < 0.5):
        raise ParameterError(
            f"spring offset l/L = {l_ratio!r} must lie in (0, 0.5): the springs sit at L/2 ± l"
        )


def admissible_ranges(
    f1: float, f2: float, l_ratio: float = 0.35, params: GlottisParameters | None = None,
    fold: int = 1,
) -> AdmissibleRanges:
    """Existence condition of (2.23) (closed form, :mod:`derivations.stiffness`)."""
    params = GlottisParameters() if params is None else params
    _check_targets(f1, f2, l_ratio)
    m = fold_masses(params, fold)
    ratio = f2 / f1
    lo, hi = _stiff.admissible_l_ratio(ratio, *m)
    return AdmissibleRanges(
        ratio=ratio,
        l_ratio=l_ratio,
        margin=float(_stiff.existence_margin(ratio, l_ratio, *m)),
        l_ratio_range=(max(float(lo), 0.0), min(float(hi), 0.5)),
        min_ratio=float(_stiff.min_frequency_ratio(l_ratio, *m)),
        optimal_l_ratio=float(_stiff.optimal_l_ratio(*m)),
    )


# ---------------------------------------------------------------------------------------
# CasADi rootfinder on r(2πi f_j) = 0, built once from the generated M, K (SX)
@functools.lru_cache(maxsize=1)
def stiffness_rootfinder() -> ca.Function:
    """``casadi.rootfinder('newton')``: (k0 [N/m], p = [f1, f2, m1, m2, m3, L, l]) → k.

    The residual is ``r(2πi f_j) / (λ_j² det M)``, ``λ_j = (2π f_j)²`` (dimensionless), with
    ``r = det(K − λ M)`` from :func:`casvoice._generated.mechanics.mass_matrix` and
    ``stiffness_matrix`` (2.5) on SX symbols.
    """
    k = ca.SX.sym("k", 2)
    p = ca.SX.sym("p", 7)
    f1, f2, m1, m2, m3, L, l = (p[i] for i in range(7))
    M = _mech.mass_matrix(m1, m2, m3, B=None)
    K = _mech.stiffness_matrix(k[0], k[1], L, l, B=None)
    detM = M[0][0] * M[1][1] - M[0][1] * M[1][0]
    res = []
    for fj in (f1, f2):
        lam = (2 * ca.pi * fj) ** 2
        A = [[K[i][j] - lam * M[i][j] for j in range(2)] for i in range(2)]
        r = A[0][0] * A[1][1] - A[0][1] * A[1][0]  # r(2πi f_j), (2.23)
        res.append(r / (lam**2 * detM))
    g = ca.Function("stiffness_residual", [k, p], [ca.vertcat(*res)], ["k", "p"], ["r"])
    opts = {"abstol": NEWTON_ABSTOL, "max_iter": NEWTON_MAX_ITER, "error_on_fail": False}
    return ca.rootfinder("stiffness_newton", "newton", g, opts)


def _scaled_residual(f1, f2, k1, k2, m, L, l) -> float:
    """max_j |r(2πi f_j)| / (λ_j² det M) (dimensionless) by the generated r_at_frequency."""
    detM = m[0] * m[1] + (m[0] + m[1]) * m[2] / 4
    out = 0.0
    for fj in (f1, f2):
        lam = (2 * math.pi * fj) ** 2
        out = max(out, abs(_stiff.r_at_frequency(fj, k1, k2, *m, L, l)) / (lam**2 * detM))
    return float(out)


def _closed_form(f1, f2, m, L, l) -> dict[str, tuple[float, float]]:
    """Both closed-form branches; a numerically negative D at margin ≥ 0 is taken as D = 0."""
    with warnings.catch_warnings(), np.errstate(invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        br = _stiff.stiffness_branches(f1, f2, *m, L, l)
    out = {name: (float(b[0]), float(b[1])) for name, b in zip(BRANCHES, br, strict=True)}
    if any(not math.isfinite(v) for kk in out.values() for v in kk):
        # Discriminant rounded below zero at the boundary: the double root D = 0.
        A, B, E = _stiff.trace_coefficients(*m, L, l)
        lam1, lam2 = (2 * math.pi * f1) ** 2, (2 * math.pi * f2) ** 2
        S, P = lam1 + lam2, lam1 * lam2
        kk = (2 * B * P / (E * S), S / (2 * B))
        out = {name: kk for name in BRANCHES}
    return out


@dataclass(frozen=True)
class StiffnessResult:
    """Solution of the inverse stiffness problem (2.23) for one fold.

    Attributes
    ----------
    k1, k2 : float
        Spring constants (N/m) at ``L/2 + l`` and ``L/2 − l`` (the chosen branch).
    f1_hz, f2_hz : float
        Natural frequencies (Hz) recomputed from ``(k1, k2)`` by ``scipy.linalg.eigh``.
    target_hz : (float, float)
        The targets ``(f1, f2)`` (Hz).
    l_ratio : float
        Spring offset ``l/L`` used.
    fold : int
        Fold whose masses were used (1 lower, 2 upper).
    branch : str
        ``"thesis"`` (smaller k1) or ``"other"``.
    branches : dict
        Every real branch, ``{"thesis": (k1, k2), "other": (k1, k2)}`` (N/m), Newton-polished.
    residual : float
        ``max_j |r(2πi f_j)| / (λ_j² det M)`` at ``(k1, k2)`` (dimensionless).
    closed_form_deviation : float
        Relative difference between the Newton and closed-form solutions (cross-check).
    newton_iterations : int
        Newton iterations from the closed-form guess (0 = the guess already met the tolerance).
    ranges : AdmissibleRanges
        The existence condition at these targets.
    """

    k1: float
    k2: float
    f1_hz: float
    f2_hz: float
    target_hz: tuple[float, float]
    l_ratio: float
    fold: int
    branch: str
    branches: dict
    residual: float
    closed_form_deviation: float
    newton_iterations: int
    ranges: AdmissibleRanges = field(repr=False)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["branches"] = {k: list(v) for k, v in self.branches.items()}
        d["target_hz"] = list(self.target_hz)
        r = d.pop("ranges")
        d["admissible_l_ratio"] = list(r["l_ratio_range"])
        d["min_frequency_ratio"] = r["min_ratio"]
        return d

    def apply_to(self, params: GlottisParameters, folds: tuple[int, ...] | None = None
                 ) -> GlottisParameters:
        """``params`` with ``l = l_ratio L`` and these springs on ``folds``.

        ``folds=None`` means both folds when their masses are equal (the symmetric case), and
        raises otherwise: invert each fold with its own masses (``fold=2``) instead.
        """
        if folds is None:
            if fold_masses(params, 1) != fold_masses(params, 2):
                raise ParameterError(
                    "the folds' masses differ (asymmetric case), so one (k1, k2) does not give "
                    "both folds the targets; pass folds=(1,) or (2,) and invert the other fold "
                    "with fold=2"
                )
            folds = (1, 2)
        changes: dict[str, float] = {"l": self.l_ratio * params.L}
        for j in folds:
            fold_masses(params, j)  # validates j
            changes[f"k{j}1"] = self.k1
            changes[f"k{j}2"] = self.k2
        return params.with_(**changes)


def invert_stiffness(
    f1: float,
    f2: float,
    l_ratio: float = 0.35,
    params: GlottisParameters | None = None,
    fold: int = 1,
    branch: str = "thesis",
) -> StiffnessResult:
    """Spring constants ``(k1, k2)`` (N/m) giving one fold natural frequencies ``f1 < f2`` (Hz).

    Solves (2.23) ``r(2πi f1) = r(2πi f2) = 0`` with ``l = l_ratio · params.L`` and the masses
    of ``fold`` (1: m11..m13, 2: m21..m23; equal in the symmetric case, so one answer serves
    both folds, see :meth:`StiffnessResult.apply_to`). ``branch`` picks ``"thesis"`` (smaller
    k1, the published 124 / 69 N/m at 100 / 105 Hz) or ``"other"``.

    Raises
    ------
    NoRealSolutionError
        When no real ``(k1, k2)`` exists; the message gives the admissible ``l/L`` range for
        these targets and the admissible ``f2/f1`` for this ``l``.
    ParameterError
        For non-positive or unordered targets, ``l/L`` outside ``(0, 1/2)``, a bad fold or
        branch name.
    """
    params = GlottisParameters() if params is None else params
    if branch not in BRANCHES:
        raise ParameterError(f"branch = {branch!r} unknown: use one of {', '.join(BRANCHES)}")
    ranges = admissible_ranges(f1, f2, l_ratio, params, fold)
    if not ranges.exists:
        raise NoRealSolutionError(
            f"no real spring constants give natural frequencies {f1:g} and {f2:g} Hz with "
            f"l/L = {l_ratio:g} (fold {fold}, (2.23)): {ranges.describe()}"
        )
    m = fold_masses(params, fold)
    L = params.L
    l = l_ratio * L
    guess = _closed_form(f1, f2, m, L, l)

    solver = stiffness_rootfinder()
    pvec = ca.DM([f1, f2, *m, L, l])
    polished: dict[str, tuple[float, float]] = {}
    iters: dict[str, int] = {}
    for name, k0 in guess.items():
        res0 = _scaled_residual(f1, f2, *k0, m, L, l)
        k_new = np.array(solver(ca.DM(k0), pvec)).ravel()
        iters[name] = int(solver.stats().get("iter_count", 0))
        ok = np.all(np.isfinite(k_new)) and np.all(k_new > 0)
        res1 = _scaled_residual(f1, f2, *k_new, m, L, l) if ok else math.inf
        # Near D = 0 the Jacobian is singular; keep whichever point has the smaller residual.
        polished[name] = (float(k_new[0]), float(k_new[1])) if res1 <= res0 else k0
    k1, k2 = polished[branch]
    k0 = np.array(guess[branch])
    dev = float(np.max(np.abs(np.array([k1, k2]) - k0) / np.abs(k0)))
    if dev > 1e-6 and ranges.margin > 1e-8:
        raise CasvoiceError(
            f"stiffness inversion: Newton ({k1:.9g}, {k2:.9g}) N/m and closed form "
            f"({k0[0]:.9g}, {k0[1]:.9g}) N/m disagree by {dev:.2e} (relative); "
            "regenerate casvoice/_generated with `python -m derivations stiffness`"
        )
    fr = natural_frequencies(
        params.with_(**{f"k{fold}1": k1, f"k{fold}2": k2, "l": l}), fold
    )
    return StiffnessResult(
        k1=k1,
        k2=k2,
        f1_hz=fr[0],
        f2_hz=fr[1],
        target_hz=(float(f1), float(f2)),
        l_ratio=float(l_ratio),
        fold=fold,
        branch=branch,
        branches=polished,
        residual=_scaled_residual(f1, f2, k1, k2, m, L, l),
        closed_form_deviation=dev,
        newton_iterations=iters[branch],
        ranges=ranges,
    )
