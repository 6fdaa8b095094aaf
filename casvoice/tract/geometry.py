"""Vocal-tract geometry along the arc length (spec §2, §5): :class:`TractGeometry` and its
constructors (uniform tube, the straight expansion of spec §6, centerline + areas, the
bundled [ø]-like ``oe`` tract, name/file lookup). CSV tables: :mod:`casvoice.tract.tables`;
imaging slices: :mod:`casvoice.tract.slices`; VocalTractLab: :mod:`casvoice.tract.vtl`.

Between samples, A, r_h and Σ⁻² are linear in s (spec §5 step 5); the lumped constants of
the flow (2.8), (2.11) are integrated on that interpolant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.integrate import cumulative_trapezoid

from .._generated import webster as W
from ..errors import GeometryError

#: Inlet area A(0) of the thesis' lumped constants, C_g h/(12 μ L2) (m²), spec §8.
THESIS_INLET_AREA = 8.22e-11 * 18e-3 / (12 * 18.7e-6 * 0.8e-3)
#: Inertance ρ ∫ ds/A of the thesis' lumped constants (kg/m⁴), spec §8.
THESIS_INERTANCE = 3.30e3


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
        circ = (2 * np.sqrt(np.pi * np.abs(area)) if self.circumference is None
                else np.array(self.circumference, dtype=float).ravel())
        kap = (np.zeros(n) if self.curvature is None
               else np.array(self.curvature, dtype=float).ravel())
        for qty, arr in (("area", area), ("circumference", circ), ("curvature", kap)):
            if len(arr) != n:
                raise GeometryError(f"geometry {self.name!r}: {qty} has {len(arr)} samples, "
                                    f"s has {n}")
        for qty, arr in (("arc length s", s), ("area", area), ("circumference", circ),
                         ("curvature", kap)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = bad[0]
                where = f"s = {s[i]:.6g} m" if np.isfinite(s[i]) else f"sample {i}"
                raise GeometryError(f"geometry {self.name!r}: {qty} is {arr[i]} at {where} "
                                    f"(sample {i})")
        dsv = np.diff(s)
        if np.any(dsv <= 0):
            i = int(np.flatnonzero(dsv <= 0)[0]) + 1
            raise GeometryError(f"geometry {self.name!r}: arc length s is not increasing at "
                                f"sample {i}: s = {s[i]:.6g} m after {s[i - 1]:.6g} m")
        s = s - s[0]
        self._check_positive("area", "m^2", area, s)
        self._check_positive("circumference", "m", circ, s)
        bound = 2 * np.sqrt(np.pi * area)
        low = np.flatnonzero(circ < bound * (1 - 1e-9))
        if low.size:
            i = low[0]
            raise GeometryError(
                f"geometry {self.name!r}: circumference C = {circ[i]:.6g} m at s = {s[i]:.6g} m "
                f"is below the isoperimetric bound 2*sqrt(pi*A) = {bound[i]:.6g} m")
        eta = np.sqrt(area / np.pi) * np.abs(kap)
        if np.any(eta >= 1):
            i = int(np.flatnonzero(eta >= 1)[0])
            raise GeometryError(
                f"geometry {self.name!r}: curvature ratio eta = sqrt(A/pi)*kappa = {eta[i]:.4g} "
                f">= 1 at s = {s[i]:.6g} m (kappa = {kap[i]:.6g} 1/m, A = {area[i]:.6g} m^2): "
                "the tube would fold onto itself")
        for name, val in (("s", s), ("area", area), ("circumference", circ), ("curvature", kap)):
            object.__setattr__(self, name, _frozen(val))
        if self.centerline is not None:
            cl = np.array(self.centerline, dtype=float)
            if cl.ndim != 2 or cl.shape[0] != n or cl.shape[1] not in (2, 3):
                raise GeometryError(f"geometry {self.name!r}: centerline must be ({n}, 2|3), "
                                    f"got {cl.shape}")
            object.__setattr__(self, "centerline", _frozen(cl))

    def _check_positive(self, qty, unit, arr, s):
        bad = np.flatnonzero(arr <= 0)
        if bad.size:
            i = bad[0]
            raise GeometryError(f"geometry {self.name!r}: {qty} = {arr[i]:.6g} {unit} is not "
                                f"positive at s = {s[i]:.6g} m (sample {i})")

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

    def inertance(self, rho: float = 1.2) -> float:
        """C_iner = ρ ∫ ds/A (kg/m⁴), (2.11); exact for A linear between samples."""
        a0, a1 = self.area[:-1], self.area[1:]
        d = (a1 - a0) / a0
        small = np.abs(d) < 1e-6
        dsafe = np.where(small, 1.0, d)
        inv_mean = np.where(small, (1 - d / 2 + d**2 / 3) / a0, np.log1p(dsafe) / (a0 * dsafe))
        return float(rho * np.sum(np.diff(self.s) * inv_mean))

    def viscous_loss(self, mu: float = 18.7e-6) -> float:
        """C_VT = (8 μ A_o/π) ∫ ds/(A r_h²) (kg/(m² s)) as spec §2 writes it; 16-point Gauss
        per segment.

        Note: Hagen–Poiseuille (Δp/ds = 8μQ/(πr⁴), Q = A_o v_o) gives (8 μ A_o/π) ∫ ds/r_h⁴
        = 8 μ A_o ∫ ds/(A r_h²) for circular sections, π times the spec's expression; the
        spec's form is kept here until that is settled.
        """
        x, w = np.polynomial.legendre.leggauss(16)
        u = (x + 1) / 2
        a = self.area[:-1, None] + np.diff(self.area)[:, None] * u
        rh = self.hydraulic_radius
        r = rh[:-1, None] + np.diff(rh)[:, None] * u
        integral = np.sum(np.diff(self.s) * ((w / 2) / (a * r**2)).sum(axis=1))
        return float(8 * mu * self.A_o / np.pi * integral)

    def lumped(self, rho: float = 1.2, mu: float = 18.7e-6) -> dict:
        """The flow's lumped constants: ``A_o``, ``A_m`` (m²), ``C_iner`` (kg/m⁴), ``C_VT``."""
        return {"A_o": self.A_o, "A_m": self.A_m, "C_iner": self.inertance(rho),
                "C_VT": self.viscous_loss(mu)}

    def summary(self, rho: float = 1.2, mu: float = 18.7e-6) -> dict:
        """``name``, ``length`` (m), lumped constants, ``max_eta`` and where it occurs."""
        i = int(np.argmax(self.eta))
        return {"name": self.name, "length": self.length, **self.lumped(rho, mu),
                "max_eta": self.max_eta, "max_eta_s": float(self.s[i])}

    # ---- resampling --------------------------------------------------------------------
    def nodal(self, n_elements: int = 100) -> NodalGeometry:
        """A, Σ⁻², r_h interpolated linearly onto N+1 equally spaced nodes (spec §5 step 5)."""
        if int(n_elements) < 1:
            raise GeometryError(f"number of elements must be >= 1, got {n_elements}")
        sn = np.linspace(0.0, self.length, int(n_elements) + 1)
        return NodalGeometry(sn, np.interp(sn, self.s, self.area),
                             np.interp(sn, self.s, self.sigma_inv2),
                             np.interp(sn, self.s, self.hydraulic_radius))

    def uncurved(self) -> TractGeometry:
        """The same tube straightened (κ ≡ 0, Σ ≡ 1)."""
        return replace(self, curvature=np.zeros_like(self.s), centerline=None,
                       name=f"{self.name} (uncurved)")

    def centerline_points(self) -> np.ndarray:
        """The centerline (m): stored points, or a planar curve integrated from the signed
        curvature (starting at the origin heading +y; positive κ bends towards +x)."""
        if self.centerline is not None:
            return np.array(self.centerline)
        heading = np.pi / 2 - cumulative_trapezoid(self.curvature, self.s, initial=0.0)
        x = cumulative_trapezoid(np.cos(heading), self.s, initial=0.0)
        y = cumulative_trapezoid(np.sin(heading), self.s, initial=0.0)
        return np.column_stack([x, y])

    def to_csv(self, path, header_comment: str = "") -> Path:
        """Write ``s, area, perimeter, curvature`` with units in the header."""
        from .tables import write_csv

        return write_csv(self, path, header_comment)


# ---- constructors --------------------------------------------------------------------------
def uniform(length: float = 0.17, area: float = 3e-4, curvature: float = 0.0,
            name: str = "uniform") -> TractGeometry:
    """A straight (or constant-curvature) tube of ``length`` (m) and ``area`` (m²)."""
    _positive("length", length, "m")
    _positive("area", area, "m^2")
    return TractGeometry([0.0, length], [area, area], curvature=[curvature, curvature],
                         name=name, source=f"uniform(length={length}, area={area})")


#: Inlet (epilarynx-like) length of :func:`expansion` (m); see its docstring.
EXPANSION_INLET_LENGTH = 0.006
#: Transition length of :func:`expansion` (m).
EXPANSION_TRANSITION_LENGTH = 0.002


def expansion(length: float = 0.3, inlet_area: float = THESIS_INLET_AREA,
              mouth_area: float = 3e-4, inlet_length: float = EXPANSION_INLET_LENGTH,
              transition_length: float = EXPANSION_TRANSITION_LENGTH,
              name: str = "expansion") -> TractGeometry:
    """The straight resonator tube of spec §6: ``inlet_area`` (m²) over ``inlet_length`` (m),
    a transition (radius linear in s) over ``transition_length`` (m), then ``mouth_area``.

    The thesis gives neither the inlet's length nor the mouth area. Its F1 values are 2–4.5 %
    above c/4L; the defaults (a 6 mm inlet, 2 mm transition, 3 cm² tube) were chosen by a
    grid search (inlet 2–20 mm, transition 1–10 mm) so that F1 at N = 100 matches the
    thesis' four anchor values (0.20, 0.71 m of set 1; 0.16, 0.50 m of set 2) to
    +1.2, −0.9, 0.0, −0.6 % (rms 0.8 %); notebook 02_vocal_tract shows the comparison.
    """
    for q, v, u in (("length", length, "m"), ("inlet_area", inlet_area, "m^2"),
                    ("mouth_area", mouth_area, "m^2"), ("inlet_length", inlet_length, "m"),
                    ("transition_length", transition_length, "m")):
        _positive(q, v, u)
    if inlet_length + transition_length >= length:
        raise GeometryError(f"expansion: inlet_length + transition_length = "
                            f"{inlet_length + transition_length} m must be < length = {length} m")
    u = np.linspace(0, 1, 9)
    r0, r1 = math.sqrt(inlet_area / math.pi), math.sqrt(mouth_area / math.pi)
    s = np.concatenate([[0.0], inlet_length + transition_length * u, [length]])
    a = np.pi * np.concatenate([[r0], r0 + (r1 - r0) * u, [r1]]) ** 2
    return TractGeometry(s, a, name=name, source=(
        f"expansion(length={length}, inlet_area={inlet_area}, mouth_area={mouth_area}, "
        f"inlet_length={inlet_length}, transition_length={transition_length})"))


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
        np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    k = 2 * sin_turn / chord
    return np.concatenate([[k[0]], k, [k[-1]]])


def from_centerline(points, area, circumference=None, name: str = "centerline",
                    source: str = "") -> TractGeometry:
    """A tube from centerline points (n, 2|3) (m) and areas (m²) at those points.

    Arc length by summed chord lengths, curvature by :func:`three_point_curvature`.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise GeometryError(f"centerline points must be an (n, 2) or (n, 3) array, got {p.shape}")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if np.any(seg <= 0):
        i = int(np.flatnonzero(seg <= 0)[0]) + 1
        raise GeometryError(f"centerline point {i} repeats point {i - 1}: arc length s is not "
                            f"increasing at s = {seg[:i].sum():.6g} m")
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return TractGeometry(s, area, circumference, three_point_curvature(p), name=name,
                         centerline=p, source=source)


def oe() -> TractGeometry:
    """The bundled [ø]-like default tract (``casvoice/data/oe.csv``, recipe in ``oe.md``)."""
    from .tables import read_csv

    ref = resources.files("casvoice") / "data" / "oe.csv"
    with resources.as_file(ref) as path:
        g = read_csv(path, name="oe")
    return g


def load(spec: str = "oe", length: float | None = None, area: float | None = None) -> TractGeometry:
    """Resolve a geometry name: ``oe``, ``uniform``, ``expansion``, a ``*.csv`` file, or
    ``vtl:SHAPE`` (VocalTractLab, extra ``[vtl]``). ``length`` (m) and ``area`` (m²) apply to
    ``uniform`` (defaults 0.17 m, 3e-4 m²) and ``expansion`` (length, default 0.3 m)."""
    key = spec.strip()
    if key.lower() == "uniform":
        return uniform(0.17 if length is None else length, 3e-4 if area is None else area)
    if key.lower() == "expansion":
        kw = {} if area is None else {"mouth_area": area}
        return expansion(0.3 if length is None else length, **kw)
    if length is not None or area is not None:
        raise GeometryError(f"--length/--area apply to 'uniform' and 'expansion', not {spec!r}")
    if key.lower() == "oe":
        return oe()
    if key.lower().startswith("vtl:"):
        from .vtl import from_vocaltractlab

        return from_vocaltractlab(key[4:])
    if key.lower().endswith(".csv"):
        from .tables import read_csv

        return read_csv(key)
    raise GeometryError(f"unknown geometry {spec!r}: use oe, uniform, expansion, FILE.csv "
                        "or vtl:SHAPE")


def _positive(name, value, unit):
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise GeometryError(f"{name} = {value!r} {unit} must be a positive finite number")
