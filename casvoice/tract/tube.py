"""The vocal-tract geometry object (spec §2, §5): :class:`TractGeometry`, its nodal
resampling, three-point curvature, and its conversion to and from CSV tables.

The lowest layer of :mod:`casvoice.tract`: it imports only :mod:`.tables` (the CSV text ↔
column arrays). The constructors and the name lookup are in :mod:`.geometry`, which re-exports
everything here; imaging slices (:mod:`.slices`) and VocalTractLab (:mod:`.vtl`) build on this
module, so every import inside the package points one way.

Between samples, A, r_h and Σ⁻² are linear in s (spec §5 step 5); the lumped constants of
the flow (2.8), (2.11) are integrated on that interpolant.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .._generated import webster as W
from ..constants import MU_AIR, RHO_AIR
from ..errors import DataFileError, GeometryError
from . import tables

#: 16-point Gauss–Legendre nodes and weights on [−1, 1] (computed once: an eigenproblem).
_GAUSS16 = np.polynomial.legendre.leggauss(16)


class NodalGeometry(NamedTuple):
    """Geometry at FEM nodes: s (m), area (m²), sigma_inv2 (1), hydraulic_radius (m)."""

    s: np.ndarray
    area: np.ndarray
    sigma_inv2: np.ndarray
    hydraulic_radius: np.ndarray


def _frozen(x) -> np.ndarray:
    a = np.array(x, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TractGeometry:
    """A curved tube around a centerline, sampled at arc lengths ``s``.

    Attributes
    ----------
    s : arc length from the glottis (m), strictly increasing; shifted so that ``s[0] = 0``.
    area : cross-sectional area A(s) (m²), positive.
    circumference : cross-section perimeter C(s) (m); default circular 2√(πA).
    curvature : centerline curvature κ(s) (1/m). A sign is allowed and only used to draw a
        planar centerline (positive bends towards +x); Σ uses |κ|.
    name : a label. centerline : optional (n, 2) or (n, 3) centerline points (m).
    source : where the data came from (free text).

    Raises :class:`~casvoice.errors.GeometryError` naming the quantity and the arc length
    when an area is not positive, s does not increase, a value is NaN, the perimeter is below
    the isoperimetric bound 2√(πA), or the curvature ratio η = √(A/π)|κ| reaches 1.
    """

    s: np.ndarray
    area: np.ndarray
    circumference: np.ndarray | None = None
    curvature: np.ndarray | None = None
    name: str = "custom"
    centerline: np.ndarray | None = field(default=None, repr=False)
    source: str = ""

    def __post_init__(self):
        s = np.array(self.s, dtype=float).ravel()
        n = len(s)
        if n < 2:
            raise GeometryError(f"geometry {self.name!r}: need at least 2 samples of s, got {n}")
        area = np.array(self.area, dtype=float).ravel()
        circ = (
            2 * np.sqrt(np.pi * np.abs(area))
            if self.circumference is None
            else np.array(self.circumference, dtype=float).ravel()
        )
        kap = (
            np.zeros(n) if self.curvature is None else np.array(self.curvature, dtype=float).ravel()
        )
        for qty, arr in (("area", area), ("circumference", circ), ("curvature", kap)):
            if len(arr) != n:
                raise GeometryError(
                    f"geometry {self.name!r}: {qty} has {len(arr)} samples, s has {n}"
                )
        for qty, arr in (
            ("arc length s", s),
            ("area", area),
            ("circumference", circ),
            ("curvature", kap),
        ):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = bad[0]
                where = f"s = {s[i]:.6g} m" if np.isfinite(s[i]) else f"sample {i}"
                raise GeometryError(
                    f"geometry {self.name!r}: {qty} is {arr[i]} at {where} (sample {i})"
                )
        dsv = np.diff(s)
        if np.any(dsv <= 0):
            i = int(np.flatnonzero(dsv <= 0)[0]) + 1
            raise GeometryError(
                f"geometry {self.name!r}: arc length s is not increasing at "
                f"sample {i}: s = {s[i]:.6g} m after {s[i - 1]:.6g} m"
            )
        s = s - s[0]
        self._check_positive("area", "m^2", area, s)
        self._check_positive("circumference", "m", circ, s)
        bound = 2 * np.sqrt(np.pi * area)
        low = np.flatnonzero(circ < bound * (1 - 1e-9))
        if low.size:
            i = low[0]
            raise GeometryError(
                f"geometry {self.name!r}: circumference C = {circ[i]:.6g} m at s = {s[i]:.6g} m "
                f"is below the isoperimetric bound 2*sqrt(pi*A) = {bound[i]:.6g} m"
            )
        eta = np.sqrt(area / np.pi) * np.abs(kap)
        if np.any(eta >= 1):
            i = int(np.flatnonzero(eta >= 1)[0])
            raise GeometryError(
                f"geometry {self.name!r}: curvature ratio eta = sqrt(A/pi)*kappa = {eta[i]:.4g} "
                f">= 1 at s = {s[i]:.6g} m (kappa = {kap[i]:.6g} 1/m, A = {area[i]:.6g} m^2): "
                "the tube would fold onto itself"
            )
        for name, val in (("s", s), ("area", area), ("circumference", circ), ("curvature", kap)):
            object.__setattr__(self, name, _frozen(val))
        if self.centerline is not None:
            cl = np.array(self.centerline, dtype=float)
            if cl.ndim != 2 or cl.shape[0] != n or cl.shape[1] not in (2, 3):
                raise GeometryError(
                    f"geometry {self.name!r}: centerline must be ({n}, 2|3), got {cl.shape}"
                )
            object.__setattr__(self, "centerline", _frozen(cl))

    def _check_positive(self, qty, unit, arr, s):
        bad = np.flatnonzero(arr <= 0)
        if bad.size:
            i = bad[0]
            raise GeometryError(
                f"geometry {self.name!r}: {qty} = {arr[i]:.6g} {unit} is not "
                f"positive at s = {s[i]:.6g} m (sample {i})"
            )

    # ---- derived quantities ------------------------------------------------------------
    @property
    def length(self) -> float:
        """Tube length L_VT (m)."""
        return float(self.s[-1])

    @property
    def hydraulic_radius(self) -> np.ndarray:
        """r_h = 2A/C (m); equals the radius for a circular section."""
        return 2 * self.area / self.circumference

    @property
    def eta(self) -> np.ndarray:
        """Curvature ratio η = √(A/π) |κ| (dimensionless), < 1."""
        return np.sqrt(self.area / np.pi) * np.abs(self.curvature)

    @property
    def sigma_inv2(self) -> np.ndarray:
        """Σ⁻² = 1 + η²/4 (dimensionless), spec §5."""
        return W.sigma_inv2(self.eta)

    @property
    def sigma(self) -> np.ndarray:
        """Sound-speed factor Σ = (1 + η²/4)^(-1/2) (dimensionless)."""
        return 1 / np.sqrt(self.sigma_inv2)

    @property
    def A_o(self) -> float:
        """Inlet area A(0) (m²)."""
        return float(self.area[0])

    @property
    def A_m(self) -> float:
        """Mouth area A(L_VT) (m²)."""
        return float(self.area[-1])

    @property
    def max_eta(self) -> float:
        """Largest curvature ratio (dimensionless)."""
        return float(np.max(self.eta))

    def inertance(self, rho: float = RHO_AIR) -> float:
        """C_iner = ρ ∫ ds/A (kg/m⁴), (2.11); exact for A linear between samples."""
        a0, a1 = self.area[:-1], self.area[1:]
        d = (a1 - a0) / a0
        small = np.abs(d) < 1e-6
        dsafe = np.where(small, 1.0, d)
        inv_mean = np.where(small, (1 - d / 2 + d**2 / 3) / a0, np.log1p(dsafe) / (a0 * dsafe))
        return float(rho * np.sum(np.diff(self.s) * inv_mean))

    def viscous_loss(self, mu: float = MU_AIR) -> float:
        """C_VT = 8 μ A_o ∫ ds/(A r_h²) (kg/(m² s)), (2.8); 16-point Gauss per segment.

        Hagen–Poiseuille: Δp/ds = 8 μ Q/(π r⁴) with Q = A_o v_o, written with the hydraulic
        radius r_h = 2A/C, is (8 μ A_o/π) ∫ ds/r_h⁴ = 8 μ A_o ∫ ds/(A r_h²) for circular
        sections; the thesis' code computes this, and its printed formula's extra 1/π is a
        misprint (spec §2).
        """
        x, w = _GAUSS16
        u = (x + 1) / 2
        a = self.area[:-1, None] + np.diff(self.area)[:, None] * u
        rh = self.hydraulic_radius
        r = rh[:-1, None] + np.diff(rh)[:, None] * u
        integral = np.sum(np.diff(self.s) * ((w / 2) / (a * r**2)).sum(axis=1))
        return float(8 * mu * self.A_o * integral)

    def lumped(self, rho: float = RHO_AIR, mu: float = MU_AIR,
               nodes: int | None = None) -> dict:
        """The flow's lumped constants: ``A_o``, ``A_m`` (m²), ``C_iner`` (kg/m⁴), ``C_VT``
        (kg/(m² s)).

        By default the integrals of (2.8), (2.11) are exact on the piecewise-linear
        interpolant. With ``nodes = N`` they are the trapezoid rule over the N+1 FEM nodes,
        as the thesis' code computes them (``conventions="reference"`` of a coupled model).
        """
        if nodes is None:
            return {"A_o": self.A_o, "A_m": self.A_m, "C_iner": self.inertance(rho),
                    "C_VT": self.viscous_loss(mu)}
        nod = self.nodal(nodes)
        a, rh = nod.area, nod.hydraulic_radius
        return {
            "A_o": float(a[0]),
            "A_m": float(a[-1]),
            "C_iner": float(rho * np.trapezoid(1 / a, nod.s)),
            "C_VT": float(8 * mu * a[0] * np.trapezoid(1 / (a * rh**2), nod.s)),
        }

    def summary(self, rho: float = RHO_AIR, mu: float = MU_AIR) -> dict:
        """``name``, ``length`` (m), lumped constants, ``max_eta`` and where it occurs."""
        i = int(np.argmax(self.eta))
        return {
            "name": self.name,
            "length": self.length,
            **self.lumped(rho, mu),
            "max_eta": self.max_eta,
            "max_eta_s": float(self.s[i]),
        }

    # ---- resampling --------------------------------------------------------------------
    def nodal(self, n_elements: int = 100) -> NodalGeometry:
        """A, Σ⁻², r_h interpolated linearly onto N+1 equally spaced nodes (spec §5 step 5)."""
        if int(n_elements) < 1:
            raise GeometryError(f"number of elements must be >= 1, got {n_elements}")
        sn = np.linspace(0.0, self.length, int(n_elements) + 1)
        return NodalGeometry(
            sn,
            np.interp(sn, self.s, self.area),
            np.interp(sn, self.s, self.sigma_inv2),
            np.interp(sn, self.s, self.hydraulic_radius),
        )

    def uncurved(self) -> TractGeometry:
        """The same tube straightened (κ ≡ 0, Σ ≡ 1)."""
        return replace(
            self, curvature=np.zeros_like(self.s), centerline=None, name=f"{self.name} (uncurved)"
        )

    def centerline_points(self) -> np.ndarray:
        """The centerline (m): stored points, or a planar curve integrated from the signed
        curvature (starting at the origin heading +y; positive κ bends towards +x)."""
        if self.centerline is not None:
            return np.array(self.centerline)
        # on demand: scipy.integrate pulls in scipy.optimize, ~0.3 s of start-up
        from scipy.integrate import cumulative_trapezoid

        heading = np.pi / 2 - cumulative_trapezoid(self.curvature, self.s, initial=0.0)
        x = cumulative_trapezoid(np.cos(heading), self.s, initial=0.0)
        y = cumulative_trapezoid(np.sin(heading), self.s, initial=0.0)
        return np.column_stack([x, y])

    def to_csv(self, path, header_comment: str = "") -> Path:
        """Write ``s, area, perimeter, curvature`` with units in the header (:func:`write_csv`)."""
        return write_csv(self, path, header_comment)


def three_point_curvature(points) -> np.ndarray:
    """Curvature (1/m) at each point of a polyline from three consecutive points,
    κ = 2 sin(turning angle)/|P_{i+1} − P_{i−1}| (the circle through them; spec §5 step 4).
    End points take their neighbour's value."""
    p = np.asarray(points, dtype=float)
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    if len(p) < 3:
        return np.zeros(len(p))
    a = p[1:-1] - p[:-2]
    b = p[2:] - p[1:-1]
    chord = np.linalg.norm(p[2:] - p[:-2], axis=1)
    sin_turn = np.linalg.norm(np.cross(a, b), axis=1) / (
        np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    )
    k = 2 * sin_turn / chord
    return np.concatenate([[k[0]], k, [k[-1]]])


def read_csv(path, name: str | None = None) -> TractGeometry:
    """Read a geometry table (format: :mod:`casvoice.tract.tables`) into a
    :class:`TractGeometry` named ``name`` (default: the file's stem).

    Raises :class:`~casvoice.errors.DataFileError` naming the file (and the line, for a
    parse error), also when the columns fail :class:`TractGeometry`'s validation.
    """
    t = tables.read_table(path)
    try:
        return TractGeometry(
            t.s,
            t.area,
            t.perimeter,
            t.curvature,
            name=name or t.path.stem,
            source=str(t.path),
        )
    except GeometryError as exc:
        raise DataFileError(f"{t.path}: {exc}") from None


def write_csv(geometry: TractGeometry, path, header_comment: str = "") -> Path:
    """Write ``geometry`` as ``s [m], area [m^2], perimeter [m], curvature [1/m]``."""
    return tables.write_table(
        path,
        geometry.s,
        geometry.area,
        geometry.circumference,
        geometry.curvature,
        header_comment,
    )
