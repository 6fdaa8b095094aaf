"""What a time-stepping scheme is, and the registry of schemes by name.

A scheme (:mod:`.thesis`, :mod:`.accurate`) is an object that carries everything a caller
needs: the named layout of its carried state ``z``, the per-step outputs (one layout for all
schemes, :data:`STEP_OUTPUTS`), its initial state, its step as one SX expression
(:meth:`Scheme.build_step`, the form to differentiate) and as SX pieces behind CasADi
conditionals (:meth:`Scheme.branched_step`, the form the engines compile), how it takes the
supraglottal pressure over a coupled step, and its step-size guard. Callers look a scheme up
with :func:`get_scheme` and never test its name.
"""

from __future__ import annotations

import numpy as np

from .. import glottis as G
from ..errors import ParameterError
from ..layout import Layout
from ..parameters import FlowCutoff, GlottisParameters

# The per-step outputs and inputs of every glottis engine are the model's (defined with it,
# so that the analysis of a run's outputs needs no engine).
STEP_INPUTS, STEP_OUTPUTS = G.STEP_INPUTS, G.STEP_OUTPUTS

#: The flow conventions by name (:class:`~casvoice.parameters.FlowCutoff`).
FLOW_CUTOFFS = FlowCutoff.values()


class Scheme:
    """Base class of the time-stepping schemes; subclasses set the attributes and methods.

    Attributes
    ----------
    name : the registry key
    summary : one line for help texts
    z : layout of the carried glottis state (always has ``x``, ``t`` and ``mode``)
    coupled_carry : extra entries the coupled engine carries after the tract state
    tract_method : the name of the coupled engine's tract step
        (:func:`casvoice.tract.steps.get_tract_method`: ``"cn"``, Crank–Nicolson (3.19);
        ``"trbdf2"``, L-stable TR-BDF2; see :mod:`.tract_step`)
    flow_cutoffs : the flow conventions the scheme implements (:class:`FlowCutoff` members)
    """

    name: str = ""
    summary: str = ""
    z: Layout
    coupled_carry: tuple = ()
    tract_method: str = "cn"
    flow_cutoffs: tuple = tuple(FlowCutoff)

    def check_flow_cutoff(self, flow_cutoff: str | FlowCutoff) -> FlowCutoff:
        """The :class:`FlowCutoff` of ``flow_cutoff`` (a member or its string), if the scheme
        implements it; :class:`ParameterError` listing the choices otherwise."""
        cutoff = FlowCutoff.parse(flow_cutoff, "flow_cutoff")
        if cutoff not in self.flow_cutoffs:
            raise ParameterError(
                f"flow_cutoff={cutoff.value!r} is not implemented in the {self.name} scheme; "
                f"it has {tuple(str(c) for c in self.flow_cutoffs)}"
            )
        return cutoff

    def initial_z(self, x0, t0: float, mode0: float) -> np.ndarray:
        """The carried state at the start, from the 9 glottis states and the mode."""
        raise NotImplementedError

    def build_step(self, P, dt, p_c=0.0, flow_cutoff: str = "eps"):
        """``(z_sym, z_next, y)``: one step as SX expressions of a fresh symbol ``z``."""
        raise NotImplementedError

    def branched_step(self, z, ps, P, dt, p_c=0.0, flow_cutoff: str = "eps",
                      prefix: str = "glottis"):
        """``call(zm, pm) -> (zg_next, y, switched)`` over CasADi conditionals (MX)."""
        raise NotImplementedError

    def coupled_pc(self, gain, mu1, z, layout: Layout):
        """p_c over a coupled step: a value held over the step or a callable of the time
        from the step's start. ``z`` is the coupled carried state, ``layout`` its layout."""
        raise NotImplementedError

    def coupled_carry_next(self, mu1, z, layout: Layout) -> list:
        """The values of :attr:`coupled_carry` after a step (none by default)."""
        return []

    def coupled_carry_initial(self, zg: np.ndarray) -> list:
        """The values of :attr:`coupled_carry` at the start (none by default)."""
        return []

    def check_step_size(self, dt: float, params: GlottisParameters,
                        tract_f1_hz: float | None = None) -> None:
        """Raise :class:`~casvoice.errors.StepSizeError` before a run whose step ``dt`` (s)
        the scheme cannot take; ``tract_f1_hz`` is the coupled tract's lowest resonance."""

    def check_outputs(self, Y: np.ndarray, params: GlottisParameters, dt: float) -> None:
        """Raise :class:`~casvoice.errors.StepSizeError` if the steps in ``Y`` (outputs, one
        column a step, :data:`STEP_OUTPUTS` rows first) were too long for the scheme."""

    def __repr__(self) -> str:
        return f"<scheme {self.name!r}: {self.summary}>"


_REGISTRY: dict[str, Scheme] = {}


def register(scheme: Scheme) -> Scheme:
    _REGISTRY[scheme.name] = scheme
    return scheme


def get_scheme(scheme: str | Scheme) -> Scheme:
    """The scheme object of a name (or the object itself), with the names in the error."""
    if isinstance(scheme, Scheme):
        return scheme
    try:
        return _REGISTRY[scheme]
    except (KeyError, TypeError):
        raise ParameterError(
            f"unknown scheme {scheme!r}; choose one of {tuple(_REGISTRY)}"
        ) from None


def scheme_names() -> tuple[str, ...]:
    return tuple(_REGISTRY)
