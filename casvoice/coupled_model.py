"""The coupled source–tract model as data (spec §6): glottis parameters + a tract geometry.

Glottis → v_o → Webster load b_1 = A(0) v_o/2 → p_c = μ_1 → back into the force through
c_p p_c (2.20)–(2.21). ``feedback=False`` is the feed-forward model: p_c is computed but
not fed back. The flow's lumped constants A_o, A_m, C_iner (and, optionally, C_VT) come from
the geometry.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace

import numpy as np

from ._generated import aerodynamics as aero
from .errors import ParameterError
from .parameters import THESIS_INITIAL_STATE, Conventions, FlowCutoff, GlottisParameters
from .tract.fem import TractSystem, tract_system
from .tract.geometry import TractGeometry, load
from .tract.resonances import dirichlet

#: F1 (Hz) kept by the tract's arrays (:meth:`~.tract.fem.TractSystem.fingerprint`), the
#: oldest dropped first: a map's row builds a model of one tube at every point, and each
#: checks its step against F1 (a generalized eigenproblem, 0.7 ms on one BLAS thread and
#: 30-40 ms on two where another process holds the second core).
_F1_BY_TRACT: dict = {}
_F1_KEPT = 256

# The reference MATLAB code's p_c coupling: p_c scaled by 0.0817 and c_p replaced by
# Y² h/(2L) with Y = 5.4e-3 m (spec §6).
REFERENCE_PC_GAIN = 0.0817
REFERENCE_Y = 5.4e-3


#: The conventions by name.
CONVENTIONS = Conventions.values()


@dataclass(frozen=True, eq=False)
class CoupledModel:
    """Glottis + Webster tract.

    glottis : glottis parameters; A_o, A_m, C_iner are overwritten from ``geometry``
    geometry : the vocal tract (:class:`~casvoice.tract.TractGeometry`)
    feedback : feed p_c back into the fold force (False: feed-forward)
    n_elements : FEM elements N (100 in the thesis)
    theta : normalized mouth resistance θ (1)
    curved : use the curvature correction Σ (False: Σ ≡ 1)
    C_VT : tract viscous loss (kg/(m² s)); ``None`` (default) takes the geometry's
        Hagen–Poiseuille value (2.8), as the thesis' code does in its coupled runs; 0 turns
        it off (the thesis found it negligible, spec §8)
    pc_coupling : ``"spec"`` (c_p from the equations) or ``"reference"`` (the MATLAB code's
        0.0817 · Y² h/(2L) in place of c_p); kept as a :class:`Conventions` member
    conventions : ``"spec"`` or ``"reference"``: the thesis' MATLAB code's conventions at
        once: its p_c coupling, the flow stopped only where ΔW1 ≤ 0 (``flow_cutoff="zero"``)
        and C_iner, C_VT by the trapezoid rule over the FEM nodes; kept as a member
    initial_state : 9 glottis states (m, m/s); the tract starts at rest
    """

    glottis: GlottisParameters = field(default_factory=GlottisParameters)
    geometry: TractGeometry = field(default_factory=lambda: load("oe"))
    feedback: bool = True
    n_elements: int = 100
    theta: float = 0.06
    curved: bool = True
    C_VT: float | None = None
    pc_coupling: Conventions = Conventions.SPEC
    conventions: Conventions = Conventions.SPEC
    initial_state: np.ndarray = field(default_factory=lambda: THESIS_INITIAL_STATE.copy())
    name: str = "coupled"

    def __post_init__(self):
        # the strings users pass become members here, once (frozen: hence object.__setattr__)
        for name in ("pc_coupling", "conventions"):
            object.__setattr__(self, name, Conventions.parse(getattr(self, name), name))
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
        g = own.pop("glottis", self.glottis)  # a whole new glottis, then any names on it
        g = g.with_(**rest) if rest else g
        return replace(self, glottis=g, **own)

    @property
    def description(self) -> str:
        """One line: the tract, the feedback, the damping and the conventions."""
        return (
            f"Glottis + {self.geometry.name} tract ({self.n_elements} elements, theta = "
            f"{self.theta}), {'feedback' if self.feedback else 'feed-forward (p_c not fed back)'}"
            f", b = {self.glottis.b11} N s/m"
            + (", the reference code's conventions" if self.reference else "")
        )

    @property
    def reference(self) -> bool:
        """True with the reference code's conventions."""
        return self.conventions is Conventions.REFERENCE

    @property
    def flow_cutoff(self) -> FlowCutoff:
        """Where the flow stops: ``"eps"`` (spec, ΔW1 ≤ ε) or ``"zero"`` (reference code)."""
        return FlowCutoff.ZERO if self.reference else FlowCutoff.EPS

    @functools.cached_property
    def parameters(self) -> GlottisParameters:
        """Glottis parameters with the flow's lumped constants from the geometry (spec §2):
        exact integrals, or the trapezoid over the FEM nodes with the reference conventions.
        Computed once per model (it is immutable: changes make a new one, :meth:`with_`):
        a map point asks for it a handful of times."""
        lump = self.geometry.lumped(self.glottis.rho, self.glottis.mu,
                                    nodes=self.n_elements if self.reference else None)
        c_vt = lump["C_VT"] if self.C_VT is None else self.C_VT
        return self.glottis.with_(
            A_o=lump["A_o"], A_m=lump["A_m"], C_iner=lump["C_iner"], C_VT=c_vt
        )

    def system(self) -> TractSystem:
        """The assembled tract (:func:`~casvoice.tract.fem.tract_system`), once per model."""
        return self._system

    def tract_f1_hz(self) -> float:
        """The tract's first resonance with π = 0 at the mouth (Hz; the accurate scheme's
        step-size check), once per model."""
        return self._tract_f1_hz

    @functools.cached_property
    def _system(self) -> TractSystem:
        return tract_system(self.geometry, self.n_elements, self.theta, self.glottis.rho,
                            self.glottis.c, self.curved)

    @functools.cached_property
    def _tract_f1_hz(self) -> float:
        key = self._system.fingerprint()
        f1 = _F1_BY_TRACT.get(key)
        if f1 is None:
            f1 = _F1_BY_TRACT[key] = float(dirichlet(self._system, 1).frequencies_hz[0])
            while len(_F1_BY_TRACT) > _F1_KEPT:
                _F1_BY_TRACT.pop(next(iter(_F1_BY_TRACT)))
        return f1

    def pc_gain(self) -> float:
        """Factor on μ_1 so that c_p · (gain μ_1) is the force per the chosen convention."""
        if not self.feedback:
            return 0.0
        if self.pc_coupling is Conventions.SPEC and not self.reference:
            return 1.0
        p = self.parameters
        cp = aero.pc_coefficient(p.H1, p.H0, p.h, p.L)
        return REFERENCE_PC_GAIN * (REFERENCE_Y**2 * p.h / (2 * p.L)) / cp


def coupled_presets() -> dict[str, CoupledModel]:
    """``feedforward`` (oe tract, b = 0.1, no feedback) and ``feedback`` (b = 0.065), spec §8."""
    g = GlottisParameters()
    b065 = g.with_(b11=0.065, b12=0.065, b21=0.065, b22=0.065)
    return {
        "feedforward": CoupledModel(glottis=g, feedback=False, name="feedforward"),
        "feedback": CoupledModel(glottis=b065, feedback=True, name="feedback"),
    }
