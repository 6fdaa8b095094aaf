"""Model parameters as data: SI units throughout, names are the spec's symbols (spec §8).

``GlottisParameters`` holds everything the glottis + flow model needs. The flow's lumped
constants (``A_o``, ``A_m``, ``C_iner``, ``C_VT``) are the thesis' published values by
default; a coupled model overwrites them from its tract geometry. Parameters are packed
into a vector (:meth:`GlottisParameters.vector`) that enters the compiled CasADi functions
as an *input*, so one compiled object serves every parameter set.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from enum import Enum

import numpy as np

from .constants import C_AIR, MU_AIR, RHO_AIR
from .errors import ParameterError


def supraglottal_height(A_o, h):
    """H1 = A_o/h (m), the channel height of the supraglottal inlet, (2.13)."""
    return A_o / h


def glottal_loss_coefficient(mu, A_o, L2, h):
    """C_g = 12 μ A_o L2/h (N s), the glottal viscous loss of (2.10)."""
    return 12 * mu * A_o * L2 / h


def inlet_area_for_loss(C_g, mu, L2, h):
    """A_o from C_g: the inverse of :func:`glottal_loss_coefficient` in A_o (m²)."""
    return C_g * h / (12 * mu * L2)


#: The thesis' published glottal loss C_g (N s), spec §8; its A_o is the lumped default.
THESIS_C_G = 8.22e-11
#: A_o of the thesis' lumped constants (m²), from C_g with the default μ, L2 and h.
THESIS_INLET_AREA = inlet_area_for_loss(THESIS_C_G, MU_AIR, 0.8e-3, 18e-3)
#: The thesis' lumped inertance ρ ∫ ds/A (kg/m⁴), spec §8.
THESIS_INERTANCE = 3.30e3


class Choice(str, Enum):
    """A model option with named values, as an enum of strings: each member equals (and
    prints as) the string users pass (``FlowCutoff.ZERO == "zero"``), so strings keep
    working; :meth:`parse` turns one into its member once, at the entry, and the code
    branches on the members. Subclasses say what each member means (:attr:`meaning`) in a
    ``_meanings()`` mapping, value → text."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @classmethod
    def _meanings(cls) -> dict[str, str]:
        return {}

    @property
    def meaning(self) -> str:
        """What the member means, in a few words (shown with the choices)."""
        return type(self)._meanings().get(self.value, "")

    @classmethod
    def values(cls) -> tuple[str, ...]:
        """The strings of the members, in their order (for ``argparse`` choices)."""
        return tuple(m.value for m in cls)

    @classmethod
    def parse(cls, value, name: str):
        """The member of ``value`` (a member or its string); :class:`ParameterError` naming
        the option ``name`` and listing the choices otherwise."""
        try:
            return cls(value)
        except (ValueError, TypeError):
            choices = ", ".join(f"{m.value!r} ({m.meaning})" if m.meaning else repr(m.value)
                                for m in cls)
            raise ParameterError(f"{name} must be one of {choices}; got {value!r}") from None


class FlowCutoff(Choice):
    """Where the glottal flow v_o is set to zero: ``EPS`` in the closed mode (ΔW1 ≤ ε, the
    spec), ``ZERO`` only where ΔW1 ≤ 0 (the thesis' reference MATLAB code)."""

    EPS = "eps"
    ZERO = "zero"

    @classmethod
    def _meanings(cls) -> dict[str, str]:
        return {"eps": "the flow stops in the closed mode, where dW1 <= eps: the spec",
                "zero": "the flow stops where dW1 <= 0: the thesis' reference code"}


class Conventions(Choice):
    """Whose conventions a coupled model follows: the spec's equations, or the thesis'
    MATLAB reference code's (``conventions``: all of them at once; ``pc_coupling``: only
    the p_c coupling)."""

    SPEC = "spec"
    REFERENCE = "reference"

    @classmethod
    def _meanings(cls) -> dict[str, str]:
        return {"spec": "the spec's equations", "reference": "the thesis' MATLAB reference code's"}


def _f(default: float, doc: str, lo: float | None = None, hi: float | None = None, strict=True,
       unit: str = "", why: str | None = None):
    """A float field with its documentation (units) and bounds in the metadata: ``lo`` the
    physical lower bound (exclusive if ``strict``), ``hi`` a physiological upper bound in
    ``unit`` (inclusive; ``why`` says where it comes from), which ``physiological=False``
    lifts."""
    return field(default=default, metadata={"doc": doc, "lo": lo, "hi": hi, "strict": strict,
                                            "unit": unit, "why": why})


#: What a parameter may be: a real number (not a bool, not complex).
_NUMBER = (int, float, np.integer, np.floating)

#: The upper bound of p_sub (Pa). Human subglottal pressure stays below ~3-4 kPa even in
#: shouting; the two-parameter maps go to 3.3 kPa. Far above it the model still runs (to
#: "F0 382 Hz" at 1 MPa) but describes no voice.
P_SUB_MAX = 5000.0
#: The upper bound of A_chink (m²), 0.5 cm².
A_CHINK_MAX = 0.5e-4
#: The ``leaky`` preset's chink (m²), 0.05 cm². Leaks of this order are what modelling
#: studies of incomplete closure vary (Cranen & Schroeter 1995, J. Phonetics 23, 165–177;
#: Zañartu et al. 2014, J. Acoust. Soc. Am. 136, 3262–3271, up to a few tenths of a cm²)
#: and what endoscopy shows as a posterior chink in many normal, mostly female, voices
#: (Södersten & Lindestad 1990). With this glottis it carries a floor of 0.18 l/s at
#: 800 Pa, against a mean flow of 0.31 l/s without it (docs/leaky-glottis.md).
LEAKY_A_CHINK = 5e-6


@dataclass(frozen=True)
class GlottisParameters:
    """Parameters of the two-mass-per-fold glottis and its flow (spec §1–3, §8).

    Fold ``j = 1`` is the lower fold, ``j = 2`` the upper; index ``i = 1`` is the narrow
    (outlet, x = L) end, ``i = 2`` the wide (inlet, x = 0) end, ``i = 3`` the midpoint mass.
    """

    rho: float = _f(RHO_AIR, "air density (kg/m^3)", 0.0)
    c: float = _f(C_AIR, "speed of sound (m/s)", 0.0)
    mu: float = _f(MU_AIR, "dynamic viscosity of air (Pa s)", 0.0)
    rho_h: float = _f(1020.0, "fold tissue density (kg/m^3)", 0.0)
    L: float = _f(6.8e-3, "fold thickness along the flow (m)", 0.0)
    h: float = _f(18e-3, "channel width (m)", 0.0)
    H0: float = _f(11.2e-3, "channel height at the wide end x = 0, at rest (m)", 0.0)
    g: float = _f(0.4e-3, "glottal gap at the narrow end x = L, at rest (m)", 0.0, strict=False)
    l: float = _f(
        0.35 * 6.8e-3,
        "spring offset from the fold midpoint (m); springs at L/2 ± l",
        0.0,
        strict=False,
    )
    m11: float = _f(1.686e-4, "lower fold, narrow-end mass (kg)", 0.0)
    m12: float = _f(0.595e-4, "lower fold, wide-end mass (kg)", 0.0)
    m13: float = _f(2.531e-4, "lower fold, midpoint mass (kg)", 0.0, strict=False)
    m21: float = _f(1.686e-4, "upper fold, narrow-end mass (kg)", 0.0)
    m22: float = _f(0.595e-4, "upper fold, wide-end mass (kg)", 0.0)
    m23: float = _f(2.531e-4, "upper fold, midpoint mass (kg)", 0.0, strict=False)
    k11: float = _f(124.0, "lower fold spring at L/2 + l (N/m)", 0.0)
    k12: float = _f(69.0, "lower fold spring at L/2 - l (N/m)", 0.0)
    k21: float = _f(124.0, "upper fold spring at L/2 + l (N/m)", 0.0)
    k22: float = _f(69.0, "upper fold spring at L/2 - l (N/m)", 0.0)
    b11: float = _f(0.1, "lower fold damper, narrow end (N s/m)", 0.0, strict=False)
    b12: float = _f(0.1, "lower fold damper, wide end (N s/m)", 0.0, strict=False)
    b21: float = _f(0.1, "upper fold damper, narrow end (N s/m)", 0.0, strict=False)
    b22: float = _f(0.1, "upper fold damper, wide end (N s/m)", 0.0, strict=False)
    # The thesis' value, kept (issue 8 §4.2). It is weak: with feedback through a wide
    # uniform tube (3 cm²) the folds overlap by up to ≈ H0 in a violent but bounded
    # oscillation, a limit of the model (the engines declare divergence only beyond 2 H0).
    k_H: float = _f(730.0, "Hertz contact stiffness (N/m^1.5); the thesis' value", 0.0,
                    strict=False)
    p_sub: float = _f(800.0, "subglottal pressure above ambient (Pa)", 0.0, P_SUB_MAX,
                      strict=False, unit="Pa",
                      why="human subglottal pressure stays below ~3-4 kPa even in shouting")
    L2: float = _f(0.8e-3, "glottal viscous-loss length in C_g (m), (2.10)", 0.0, strict=False)
    eps: float = _f(2.5e-5, "flow/force switching threshold on the opening dW1 (m)", 0.0)
    A_o: float = _f(
        THESIS_INLET_AREA,
        "vocal-tract inlet area A(0) (m^2); lumped default from C_g = 8.22e-11 N s",
        0.0,
    )
    A_m: float = _f(3e-4, "mouth area A(L_VT) (m^2)", 0.0)
    C_iner: float = _f(THESIS_INERTANCE, "inertance rho * int ds/A (kg/m^4), (2.11)", 0.0)
    C_VT: float = _f(
        0.0, "vocal-tract viscous loss coefficient (kg/(m^2 s)), (2.8)", 0.0, strict=False
    )
    # A posterior glottal opening in parallel with the membranous channel, open in every
    # phase (derivations/leak.py). The last parameter, so that the vector of every other
    # parameter keeps its order; 0 builds exactly the thesis' glottis.
    A_chink: float = _f(
        0.0, "posterior glottal opening area (m^2), a chink that never closes; 0: no leak", 0.0,
        A_CHINK_MAX, strict=False, unit="m^2",
        why="a posterior chink in phonation stays well below 0.5 cm^2; wider, the glottis is "
            "abducted for breathing, not voicing")
    # Not a model parameter (not in names() or vector()): whether the physiological upper
    # bounds (metadata "hi") apply. A field, so that it travels with the parameters through
    # with_(), dataclasses.replace and every engine that validates them again.
    physiological: bool = field(default=True, metadata={
        "doc": "check the physiological upper bounds (p_sub <= 5000 Pa); False lifts them",
        "flag": True})

    # ---- derived quantities -------------------------------------------------------
    @property
    def H1(self) -> float:
        """Supraglottal channel height A_o/h (m), (2.13)."""
        return supraglottal_height(self.A_o, self.h)

    @property
    def C_g(self) -> float:
        """Glottal loss coefficient 12 μ A_o L2/h (N s), (2.10)."""
        return glottal_loss_coefficient(self.mu, self.A_o, self.L2, self.h)

    # ---- packing ------------------------------------------------------------------
    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Parameter names in vector order (the ``physiological`` flag is not a parameter)."""
        return tuple(f.name for f in fields(cls) if not f.metadata.get("flag"))

    def vector(self) -> np.ndarray:
        """All parameters as a float vector in :meth:`names` order (the compiled functions' input)."""
        return np.array([getattr(self, n) for n in self.names()], dtype=float)

    def with_(self, **changes) -> GlottisParameters:
        """A copy with some fields changed (validated). ``physiological`` takes a bool, or
        0/1 (as ``--set physiological=0`` gives it)."""
        changes = dict(changes)
        flag = {}
        if "physiological" in changes:
            v = changes.pop("physiological")
            if not (isinstance(v, (bool, np.bool_)) or (isinstance(v, _NUMBER) and v in (0, 1))):
                raise ParameterError(f"physiological = {v!r} must be True/False (or 1/0): "
                                     "whether the physiological upper bounds apply")
            flag["physiological"] = bool(v)
        unknown = set(changes) - set(self.names())
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {sorted(unknown)}; known: {', '.join(self.names())}"
            )
        for k, v in changes.items():
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, _NUMBER):
                raise ParameterError(f"parameter {k} = {v!r} is not a number ({self.doc(k)})")
        return replace(self, **{k: float(v) for k, v in changes.items()}, **flag).validated()

    def to_dict(self) -> dict:
        """The parameters by name, with the derived ``H1`` and ``C_g``; ``physiological``
        only where it is False (the bounds were lifted)."""
        d = asdict(self)
        if d.pop("physiological") is False:
            d["physiological"] = False
        d["H1"] = self.H1
        d["C_g"] = self.C_g
        return d

    @classmethod
    def doc(cls, name: str) -> str:
        for f in fields(cls):
            if f.name == name:
                return f.metadata["doc"]
        raise ParameterError(f"unknown parameter {name!r}")

    def validated(self) -> GlottisParameters:
        """Return self, or raise :class:`ParameterError` naming the non-physical quantity.

        Every parameter must be a finite number above its physical lower bound; those with a
        physiological upper bound (``p_sub`` <= :data:`P_SUB_MAX` Pa) must stay below it
        unless ``physiological`` is False.
        """
        if not isinstance(self.physiological, (bool, np.bool_)):
            raise ParameterError(f"physiological = {self.physiological!r} must be True or "
                                 "False (whether the physiological upper bounds apply)")
        for f in fields(self):
            if f.metadata.get("flag"):
                continue
            v = getattr(self, f.name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, _NUMBER) \
                    or not math.isfinite(v):
                raise ParameterError(
                    f"parameter {f.name} = {v!r} is not a finite number ({f.metadata['doc']})"
                )
            lo, strict = f.metadata["lo"], f.metadata["strict"]
            if lo is not None and (v <= lo if strict else v < lo):
                rel = ">" if strict else ">="
                raise ParameterError(
                    f"parameter {f.name} = {v:g} is non-physical: it must be {rel} {lo:g} ({f.metadata['doc']})"
                )
            hi = f.metadata["hi"]
            if hi is not None and self.physiological and v > hi:
                raise ParameterError(
                    f"parameter {f.name} = {v:g} {f.metadata['unit']} is above its "
                    f"physiological bound {hi:g} {f.metadata['unit']} "
                    f"({f.metadata['doc']}; {f.metadata['why']}): lower it, or lift the "
                    "bound on purpose with physiological=False (GlottisParameters(..., "
                    "physiological=False) or params.with_(physiological=False); on the "
                    "command line --set physiological=0)"
                )
        if self.l >= self.L / 2:
            raise ParameterError(
                f"spring offset l = {self.l:g} m must be below L/2 = {self.L / 2:g} m "
                "(the springs sit at L/2 ± l on the fold)"
            )
        if self.g >= self.H0:
            raise ParameterError(
                f"glottal gap g = {self.g:g} m must be below H0 = {self.H0:g} m: the channel "
                "narrows from H0 at the inlet to g at the outlet (the force law (2.19) assumes "
                "ΔW2 > ΔW1)"
            )
        if self.eps >= self.H0:
            raise ParameterError(
                f"threshold eps = {self.eps:g} m must be far below H0 = {self.H0:g} m"
            )
        return self


def parameter_label(name: str) -> str:
    """An axis label for the parameter ``name``: ``"p_sub (Pa)"``, the unit from the
    parameter's documentation (:class:`GlottisParameters`), ``"tube
    length (m)"`` for ``length``; any other text (already a label) as it is."""
    if name == "length":
        return "tube length (m)"
    if name not in GlottisParameters.names():
        return name
    doc = GlottisParameters.doc(name)
    # the first " (...)" of the doc that is not an equation number: "(kg/(m^2 s)), (2.8)"
    k = doc.find(" (")
    while k >= 0:
        depth, j = 0, k + 1
        for j in range(k + 1, len(doc)):
            depth += {"(": 1, ")": -1}.get(doc[j], 0)
            if depth == 0:
                break
        unit = doc[k + 2 : j]
        if unit and not unit.replace(".", "").isdigit():
            return f"{name} ({unit})"
        k = doc.find(" (", j)
    return name


#: The glottis' state in the package's order: the fold displacements w11, w12, w21, w22 (m),
#: their velocities dw11 … dw22 (m/s) and the glottal flow velocity v_o (m/s).
STATE_NAMES = ("w11", "w12", "w21", "w22", "dw11", "dw12", "dw21", "dw22", "v_o")
#: Initial state of spec §8 (closed glottis), in the order of :data:`STATE_NAMES` (m, m/s).
THESIS_INITIAL_STATE = np.array(
    [3.4388213e-4, -1.3732215e-4, -3.4388213e-4, 1.3732215e-4,
     0.0792975, -0.0334912, -0.0792975, 0.0334912, 0.0]
)  # fmt: skip


@dataclass(frozen=True)
class Preset:
    """A named starting point: parameters, initial state and a description."""

    name: str
    description: str
    parameters: GlottisParameters
    initial_state: np.ndarray = field(default_factory=lambda: THESIS_INITIAL_STATE.copy())

    def with_parameters(self, **changes) -> Preset:
        """The same preset with some parameters changed (validated)."""
        return replace(self, parameters=self.parameters.with_(**changes)) if changes else self


def _presets() -> dict[str, Preset]:
    base = GlottisParameters()
    return {
        "glottis": Preset(
            "glottis",
            "Symmetric glottis alone (spec §8 reference set, lumped flow constants, b = 0.1 N s/m, no tract)",
            base,
        ),
        "glottis-asym": Preset(
            "glottis-asym",
            "Asymmetric glottis alone: m21 = 1.2 m11, all else as 'glottis' (thesis Fig. 2.6)",
            base.with_(m21=1.2 * base.m11),
        ),
        "leaky": Preset(
            "leaky",
            "Leaky glottis alone: a posterior chink A_chink = 0.05 cm^2 that never closes, all "
            "else as 'glottis'",
            base.with_(A_chink=LEAKY_A_CHINK),
        ),
        "glottis-stiff": Preset(
            "glottis-stiff",
            "Stiffer glottis of the second straight-tube set (k1 = 682, k2 = 379.5 N/m, g = 0.2 mm, p_sub = 1800 Pa)",
            base.with_(k11=682.0, k21=682.0, k12=379.5, k22=379.5, g=0.2e-3, p_sub=1800.0),
        ),
    }


#: The glottis-alone presets; :data:`casvoice.presets.PRESETS` is the registry of all presets.
GLOTTIS_PRESETS: dict[str, Preset] = _presets()
