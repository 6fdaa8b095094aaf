"""What a run returns: :class:`Simulation` (the signals, initial point first) and
:class:`RunState` (everything the run carries at its end, to continue it exactly), and
:func:`simulation_from`, which assembles the first from an engine's per-step outputs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import glottis as G
from ..errors import ParameterError
from ..parameters import FlowCutoff, GlottisParameters
from .scheme import STEP_OUTPUTS, Scheme, get_scheme

Y = STEP_OUTPUTS
_NUMBER = (int, float, np.integer, np.floating)  # a real number (a bool is refused apart)


@dataclass(frozen=True)
class RunState:
    """Everything a run carries at time ``t``, to continue it exactly where it stopped.

    scheme : the scheme's name; z : the carried vector in the scheme's layout (the glottis
    state of ``scheme.z``; in a coupled run followed by the tract's ξ and σ = μ + (2ρ/Δt) ξ at
    its ``n_nodes`` nodes and the scheme's extra numbers, see
    :func:`casvoice.engines.coupled.state_layout`); dt : the step it was taken with (s);
    rho : the air density of the tract's σ (kg/m³); n_nodes : tract nodes, None for the
    glottis alone. ``Simulation.final_state`` is one; ``simulate(..., state=...)`` starts
    from one, and a run split in two this way equals the unbroken run to rounding.
    """

    scheme: str
    z: np.ndarray
    dt: float
    n_nodes: int | None = None
    rho: float | None = None

    @property
    def _glottis(self):
        sch = get_scheme(self.scheme)
        return sch.z, self.z[: sch.z.size]

    @property
    def t(self) -> float:
        """Time (s)."""
        lay, zg = self._glottis
        return float(zg[lay["t"]])

    @property
    def x(self) -> np.ndarray:
        """The 9 glottis states (m, m/s)."""
        lay, zg = self._glottis
        return zg[lay["x"]]

    @property
    def mode(self) -> float:
        """1 open, 0 closed."""
        lay, zg = self._glottis
        return float(zg[lay["mode"]])

    def to_json(self) -> dict:
        return {"scheme": self.scheme, "z": [float(v) for v in self.z], "dt": self.dt,
                "n_nodes": self.n_nodes, "rho": self.rho}

    @classmethod
    def from_json(cls, d: dict) -> RunState:
        try:
            return cls(str(d["scheme"]), np.array(d["z"], dtype=float), float(d["dt"]),
                       None if d.get("n_nodes") is None else int(d["n_nodes"]),
                       None if d.get("rho") is None else float(d["rho"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ParameterError(f"not a run state ({exc}): it needs scheme, z and dt") from None

    def glottis_z(self, scheme: Scheme) -> np.ndarray:
        """The glottis part of the carried state, for ``scheme`` (it must be the same)."""
        if scheme.name != self.scheme:
            raise ParameterError(
                f"a state of the {self.scheme} scheme cannot start a run of the {scheme.name} "
                "scheme (they carry different numbers); use the same scheme"
            )
        return np.array(self.z[: scheme.z.size], dtype=float)


def run_state(state, scheme: Scheme, coupled: bool = False) -> RunState:
    """``state`` checked as the start of a run of ``scheme``: a :class:`RunState` (a run's
    ``final_state``) or its :meth:`~RunState.to_json` dict, of the same scheme, with a
    finite carried vector of the length its layout has (the glottis' ``scheme.z``; in a
    coupled state followed by ξ and σ at ``n_nodes`` nodes and ``scheme.coupled_carry``), a
    positive ``dt`` (s) and, with a tract, a positive ``rho`` (kg/m³). A ``coupled`` run
    needs a coupled state: a glottis-alone state has no tract to continue. Raises
    :class:`ParameterError` naming what is wrong; returns the :class:`RunState`."""
    if isinstance(state, dict):
        state = RunState.from_json(state)
    if not isinstance(state, RunState):
        raise ParameterError(
            f"state must be a RunState (another run's final_state) or its to_json() dict, "
            f"got {type(state).__name__}; to start from a 9-state (m, m/s) pass x0= (the "
            "glottis alone) or model.with_(initial_state=...) (a coupled model)"
        )
    get_scheme(state.scheme)  # an unknown scheme name: named with the known ones
    state.glottis_z(scheme)  # the same scheme
    z = np.asarray(state.z)
    if z.ndim != 1 or not (np.issubdtype(z.dtype, np.floating)
                           or np.issubdtype(z.dtype, np.integer)):
        raise ParameterError(f"state.z must be a vector of numbers, got shape {z.shape} of "
                             f"{z.dtype}")
    dt = state.dt
    if isinstance(dt, bool) or not isinstance(dt, _NUMBER) or not dt > 0 \
            or not np.isfinite(dt):
        raise ParameterError(f"state.dt = {dt!r} s must be a positive step (the run's dt)")
    glottis, n = scheme.z.size, state.n_nodes
    if n is None:
        if coupled:
            raise ParameterError(
                f"this state is of the glottis alone ({glottis} numbers of the {scheme.name} "
                "scheme: no tract state ξ, σ at the nodes, no n_nodes, no rho), and a coupled "
                "run continues a coupled run's final_state; to start the tract at rest from "
                "this glottis state, pass model.with_(initial_state=state.x) and "
                "initial_mode='open' if state.mode else 'closed'"
            )
        size, what = glottis, "its glottis alone"
    else:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
            raise ParameterError(f"state.n_nodes = {n!r} must be a whole number of tract "
                                 "nodes, at least 3 (2 elements)")
        rho = state.rho
        if isinstance(rho, bool) or not isinstance(rho, _NUMBER) \
                or not rho > 0 or not np.isfinite(rho):
            raise ParameterError(f"state.rho = {rho!r} kg/m^3 must be the positive air "
                                 "density of the run the state comes from")
        carry = len(scheme.coupled_carry)
        size = glottis + 2 * n + carry
        what = (f"{glottis} for the glottis, {2 * n} for the tract's ξ and σ at its {n} "
                f"nodes" + (f", {carry} carried by the {scheme.name} scheme" if carry else ""))
    if z.shape[0] != size:
        raise ParameterError(f"state.z has {z.shape[0]} numbers, and a state of the "
                             f"{scheme.name} scheme has {size} numbers ({what})")
    if not np.all(np.isfinite(z)):
        raise ParameterError(f"state.z is not finite at entries "
                             f"{np.flatnonzero(~np.isfinite(z)).tolist()[:10]}: a run state "
                             "holds finite numbers")
    return state



@dataclass
class Simulation:
    """Result of a glottis simulation (SI units).

    ``t`` (s) has the initial time first; ``x`` (m, m/s) the states in
    :data:`casvoice.parameters.STATE_NAMES` order; ``mode`` 1 open / 0 closed;
    ``switch_times`` (s) and ``switch_to_open`` (bool) the located mode switches (all of
    them, also in a decimated run); ``every``: the results hold every ``every``-th step.
    """

    t: np.ndarray
    x: np.ndarray
    mode: np.ndarray
    switch_times: np.ndarray
    switch_to_open: np.ndarray
    params: GlottisParameters
    dt: float
    scheme: str
    wall_s: float
    compiled: bool
    flow_cutoff: FlowCutoff = FlowCutoff.EPS
    every: int = 1
    steps: int = -1  # steps taken up to the duration (set by the engines)
    final_state: RunState | None = None  # the carried state at the last step

    def __post_init__(self):
        if self.steps < 0:
            self.steps = len(self.t) - 1

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def state(self, name: str) -> np.ndarray:
        """One state's time series by name (:data:`~casvoice.parameters.STATE_NAMES`)."""
        return self.x[:, G.X[name]]

    @property
    def dW1(self) -> np.ndarray:
        """Opening at the narrow end ΔW1 (m)."""
        return G.narrow_opening(self.state("w11"), self.state("w21"), self.params.g)

    @property
    def dW2(self) -> np.ndarray:
        """Opening at the wide end ΔW2 (m)."""
        return G.wide_opening(self.state("w12"), self.state("w22"), self.params.H0)

    @property
    def glottal_area(self) -> np.ndarray:
        """A_g = h ΔW1 where ΔW1 > 0, else 0 (m²), spec §7."""
        return self.params.h * np.maximum(self.dW1, 0.0)

    @property
    def contact_depth(self) -> np.ndarray:
        """The folds' contact depth max(0, −ΔW1) (m): how far the lower masses press into
        each other (the Hertz contact's penetration, spec §2), zero while the glottis is
        open. It rises at each closure and falls at each opening, as the contact signal of
        an electroglottograph does: a model-made EGG (``casvoice simulate --wav F.wav
        --wav-contact``). (The upper masses never touch at the thesis' parameters.)"""
        return np.maximum(-self.dW1, 0.0)

    @property
    def flow(self) -> np.ndarray:
        """Glottal volume flow A_o v_o (m³/s)."""
        return self.params.A_o * self.state("v_o")


def simulation_from(Yr, params, dt, scheme: Scheme, wall, compiled, flow_cutoff, cls=None,
                    decimated=None, every: int = 1, **extra):
    """Assemble a :class:`Simulation` (or ``cls``) from the outputs ``Yr`` (ny, 1 + steps;
    :data:`~.scheme.STEP_OUTPUTS` rows first), initial point first; the arrays are views.
    ``decimated`` (of :func:`run_chunks`) gives the full-rate switches and step count."""
    t_switch, mode = Yr[Y["t_switch"], 1:], Yr[Y["mode"]]
    if decimated is None:
        sw = t_switch >= 0
        switches, steps = (t_switch[sw], mode[1:][sw] > 0.5), Yr.shape[1] - 1
    else:
        switches, steps = decimated["switches"], decimated["steps"]
    return (cls or Simulation)(
        t=Yr[Y["t"]],
        x=Yr[Y["x"]].T,
        mode=mode,
        switch_times=switches[0],
        switch_to_open=switches[1],
        params=params,
        dt=dt,
        scheme=scheme.name,
        wall_s=wall,
        compiled=compiled,
        flow_cutoff=FlowCutoff.parse(flow_cutoff, "flow_cutoff"),
        every=every,
        steps=steps,
        **extra,
    )
