"""Regime maps over two parameters (issue 19 item 1): the two-parameter sibling of the
straight-tube sweep.

``regime_map(model, x, y)`` runs one simulation per point of the grid ``x`` × ``y`` (two
:class:`Axis`) on :func:`casvoice.sweeps.run_sweep`'s process pool, with its JSON Lines store
(a header naming the grid, the model and the seeding; another one refused; failed points
recorded with their reason; Ctrl-C keeps the finished points; a rerun computes only what is
missing). Each point reports its regime, F0, the open quotient and the **largest Lyapunov
exponent of the Poincaré map** (1/s):

* the point's model (:class:`MapModel`: the glottis alone, or coupled to a straight tube of
  a case or to a bundled tract, with feedback or not) runs ``transient`` s of the accurate
  scheme, then a window of at least :data:`MIN_PERIODS` periods from there, analysed as the
  sweeps do: F0 from the openings where the glottis closes in every period, else from the
  signal ΔW1 (:func:`~casvoice.analysis.oscillation.analyse_oscillation`, which also gives
  the regime of the signal, ``regime_signal``);
* from the same state at the end of the transient, the **largest Lyapunov exponent of the
  Poincaré map** λ (1/s, the flow direction excluded; :mod:`casvoice.continuation.lyapunov`):
  for the glottis alone by the Poincaré map on the level section Σ_L = {ΔW1 = L, rising}
  (L the mid-range of ΔW1 in the window above ε, the lowest ΔW1 or ε where the folds close,
  re-armed halfway down to that) iterated with its Jacobian, one tangent vector over at
  least ``periods`` crossings after :data:`ALIGN_CROSSINGS`; for the coupled model by the
  compiled tangent run (the engine's step with its forward derivative, one tangent vector,
  the flow direction and the state's exact symmetries divided out every 500 steps) over
  ``periods`` cycles after :data:`ALIGN_CROSSINGS` (``section_level_m`` is then None).
  That run *is* the coupled point's window: its nominal half is the accurate step, so the
  signal is analysed from it (:func:`~casvoice.continuation.lyapunov.tangent_window`) and
  the orbit is stepped once, not twice; where the tangent fails, a plain window is run.
  Both differentiate through the located switches. λ < 0 on a stable periodic orbit (it is
  log|λ1|/T there, λ1 the largest Floquet multiplier), ≈ 0 on a torus, > 0 for chaos.
  ``lyapunov_spread`` is its convergence: the largest distance of the running estimate from
  the final one over the last half of the run; ``lyapunov_method`` says which estimate.

The map's ``regime`` (:data:`MAP_REGIMES`) is the signal's, except where λ decides: where the
signal is not periodic (``irregular`` or ``quasi-periodic``), ``chaotic`` where λ exceeds its
spread, ``quasi-periodic`` where |λ| is within it, ``irregular`` otherwise (λ below −spread:
still contracting, e.g. a long transient); and where the signal repeats (``periodic``,
``period-k``) but λ exceeds its spread, ``chaotic`` too: no periodic orbit is unstable and
attracting at once, and a thin chaotic band (measured on the glottis alone at 3100 Pa:
cycle lengths alternating 7.615/7.625 ms, neighbouring runs parting at ~50–100 1/s) repeats
within the signal's tolerance. ``regime_signal`` keeps the signal's own label.

Seeding (``start_from``): ``"independent"``, every point from the model's default initial
state; ``"neighbour"``, every point from the whole end state of a neighbour on the grid
(:func:`grid_seeds`): the first column as one line up the y axis, each row as a line along x
from its first point. The rows run in parallel on the pool, and a seeded point needs only
a short transient (``seeded_transient``, 0.08 s against 0.3 s from the default state). Every
point's seed is fixed by the grid, not by the order the points finish in, so a resumed map
equals an unbroken one. At bistable points the two modes may differ: the store's header and
the result name the mode.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..analysis.metrics import pulse_metrics
from ..analysis.oscillation import REGIMES, analyse_oscillation
from ..continuation.lyapunov import (
    ALIGN_CROSSINGS,
    MAX_RETURN_S,
    MIN_PERIODS,
    section_lyapunov,
    tangent_scales,
    tangent_window,
)
from ..continuation.sections import mid_level
from ..coupled_model import CoupledModel
from ..engines import simulate
from ..engines.coupled import chunk_function as coupled_chunk_function
from ..engines.run import N_OUTER, STEPS_INNER, RunState, chunk_function
from ..engines.tangent import TANGENT_STEPS, shifted_step_function, tangent_chunk_function
from ..errors import CasvoiceError, DivergenceError, ParameterError
from ..parameters import GlottisParameters
from ..presets import get_preset, is_coupled
from ..sweeps import SweepResult, run_sweep
from ..tract.geometry import load
from .straight_tube import GEOMETRY_PARAMETERS, _f1, tube_model, tube_set

#: The axes beside the glottis parameters: the straight tube's ``length`` (m) or its ``F1``
#: (Hz, the tube length from the quarter-wave law L = c/(4 F1)), the Steinecke–Herzel
#: asymmetry ``Q`` (1) and the ``mass_ratio`` m2j/m1j (1).
EXTRA_AXES = {"length": "m", "F1": "Hz", "Q": "1", "mass_ratio": "1"}
#: The regimes of a map point: the signal's (:data:`~casvoice.analysis.oscillation.REGIMES`)
#: and ``chaotic``, a point whose Lyapunov exponent is positive beyond its spread.
MAP_REGIMES = (*REGIMES, "chaotic")
#: How a map seeds its points (module docstring).
START_FROM = ("independent", "neighbour")
#: The transient of a point seeded by its neighbour's end state (s): the seed is on a nearby
#: attractor already. Two of the engine's chunks at Δt = 2e-5 s.
SEEDED_TRANSIENT = 0.08
#: The least analysed time of a point (s), beside at least :data:`MIN_PERIODS` + 1.5
#: periods (and, coupled, the tangent run's ALIGN_CROSSINGS + ``periods``), which set the
#: window above 50 ms wherever F0 < 500 Hz. Measured on set 2's 10 × 10 plane
#: (docs/maps.md): a 50 ms floor and a 100 ms one classify 99 of the 100 points alike.
WINDOW = 0.05
#: The default points per axis (the issue's 50 × 50).
DEFAULT_COUNT = 50
#: The most points an axis takes.
MAX_COUNT = 1000
def _unit(name: str) -> str:
    if name in EXTRA_AXES:
        return EXTRA_AXES[name]
    doc = GlottisParameters.doc(name)
    return doc[doc.rfind("(") + 1: doc.rfind(")")] if "(" in doc else ""


@dataclass(frozen=True)
class Axis:
    """One axis of a map: ``count`` values of ``name`` evenly spaced from ``start`` to
    ``stop`` (in the quantity's SI unit, :attr:`unit`; ``count`` = 1: ``start`` alone).
    ``name`` is a :class:`~casvoice.parameters.GlottisParameters` field or one of
    :data:`EXTRA_AXES`."""

    name: str
    start: float
    stop: float
    count: int = DEFAULT_COUNT

    def __post_init__(self):
        known = (*GlottisParameters.names(), *EXTRA_AXES)
        if self.name not in known:
            raise ParameterError(f"unknown map axis {self.name!r}; choose a glottis parameter "
                                 f"({', '.join(GlottisParameters.names())}) or "
                                 f"{', '.join(EXTRA_AXES)}")
        for what, v in (("START", self.start), ("STOP", self.stop)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) \
                    or not math.isfinite(v):
                raise ParameterError(f"map axis {self.name}: {what} = {v!r} {self.unit} must "
                                     "be a finite number")
        if isinstance(self.count, bool) or not isinstance(self.count, (int, np.integer)) \
                or not 1 <= self.count <= MAX_COUNT:
            raise ParameterError(f"map axis {self.name}: COUNT = {self.count!r} must be a "
                                 f"whole number of points in [1, {MAX_COUNT}]")
        object.__setattr__(self, "start", float(self.start))
        object.__setattr__(self, "stop", float(self.stop))
        object.__setattr__(self, "count", int(self.count))

    @property
    def unit(self) -> str:
        """The SI unit of the axis' quantity ("1" for a ratio)."""
        return _unit(self.name)

    @classmethod
    def parse(cls, text: str, option: str = "axis") -> Axis:
        """``NAME=START:STOP:COUNT`` (SI units; ``NAME=START:STOP`` takes
        :data:`DEFAULT_COUNT` points), with a :class:`ParameterError` naming ``option``."""
        name, eq, rng = str(text).partition("=")
        parts = rng.split(":")
        if not eq or len(parts) not in (2, 3):
            raise ParameterError(f"{option} expects NAME=START:STOP:COUNT (e.g. "
                                 f"p_sub=1000:2600:50, SI units), got {text!r}")
        try:
            start, stop = float(parts[0]), float(parts[1])
            count = int(parts[2]) if len(parts) == 3 else DEFAULT_COUNT
        except ValueError:
            raise ParameterError(f"{option} {text}: START and STOP must be numbers and COUNT a "
                                 "whole number of points") from None
        try:
            return cls(name.strip(), start, stop, count)
        except ParameterError as exc:
            raise ParameterError(f"{option} {text}: {exc}") from None

    def values(self) -> np.ndarray:
        """The axis' values (its unit)."""
        return np.linspace(self.start, self.stop, self.count)

    def to_json(self) -> dict:
        return {"name": self.name, "start": self.start, "stop": self.stop, "count": self.count,
                "unit": self.unit}


@dataclass(frozen=True)
class MapModel:
    """What a map is of: the glottis of a straight-tube ``case`` (set1, set2) on its tube, of
    a glottis ``preset`` alone, of a coupled preset, or of a glottis preset coupled to a
    bundled ``tract`` (oe); ``glottis_only``: the glottis alone (with the lumped flow
    constants of the tube or tract it would load); ``feedback``: p_c fed back to the folds
    (coupled only); ``fixed``: the other quantities ({name: SI value}: glottis parameters,
    ``length``, ``F1``, ``Q``, ``mass_ratio``); ``n_elements``: FEM elements of the tube.

    Exactly one of ``case`` and ``preset`` (default: ``preset="glottis"``); ``tract`` only
    with a glottis preset.
    """

    case: str | None = None
    preset: str | None = None
    tract: str | None = None
    glottis_only: bool = False
    feedback: bool = True
    fixed: dict = field(default_factory=dict)
    n_elements: int = 100

    def __post_init__(self):
        if self.case is not None and self.preset is not None:
            raise ParameterError(f"a map is of one model: --case {self.case} or --preset "
                                 f"{self.preset}, not both")
        if self.case is None and self.preset is None:
            object.__setattr__(self, "preset", "glottis")
        if self.case is not None:
            tube_set(self.case)  # an unknown case: named with the known ones
            if self.tract is not None:
                raise ParameterError(f"--case {self.case} is a straight tube: --tract "
                                     f"{self.tract} goes with --preset")
        else:
            get_preset(self.preset)  # an unknown preset: named with the known ones
            if self.tract is not None and is_coupled(self.preset):
                raise ParameterError(f"--preset {self.preset} has its own tract: --tract "
                                     "goes with a glottis preset (glottis, glottis-asym, "
                                     "glottis-stiff)")
            if self.tract is not None:
                load(self.tract)  # an unknown tract: named with the known ones
        if not isinstance(self.fixed, dict):
            raise ParameterError(f"fixed = {self.fixed!r} must be a dict {{name: SI value}}")
        fixed = {}
        for k, v in sorted(self.fixed.items()):
            if k == "physiological":  # the flag of the bounds: GlottisParameters checks it
                fixed[k] = v
                continue
            try:
                Axis(k, v, v, 1)  # a known name and a finite value
            except ParameterError as exc:
                raise ParameterError(f"--set {k}={v}: {exc}") from None
            fixed[k] = float(v)
        object.__setattr__(self, "fixed", fixed)

    @property
    def coupled(self) -> bool:
        """The glottis drives a tube or tract (False for the glottis alone)."""
        if self.glottis_only:
            return False
        return self.case is not None or self.tract is not None or is_coupled(self.preset)

    @property
    def tube(self) -> bool:
        """The model has a straight tube (``length`` and ``F1`` apply)."""
        return self.case is not None

    def to_json(self) -> dict:
        return {"case": self.case, "preset": self.preset, "tract": self.tract,
                "glottis_only": self.glottis_only, "feedback": bool(self.feedback),
                "fixed": self.fixed, "n_elements": int(self.n_elements)}

    def describe(self) -> str:
        """One line: which model, coupled or not."""
        what = f"case {self.case}" if self.case else f"preset {self.preset}" + (
            f" + {self.tract} tract" if self.tract else "")
        how = ("glottis alone" if not self.coupled
               else "feedback" if self.feedback else "feed-forward")
        return f"{what} ({how})"

    # ---- one point -----------------------------------------------------------------
    def check_axes(self, x: Axis, y: Axis) -> None:
        """Refuse axes this model cannot vary: the same quantity twice, one the ``fixed``
        values set too, a tube quantity without a tube, a flow constant a tube sets."""
        if x.name == y.name:
            raise ParameterError(f"both axes are {x.name}: map two different quantities")
        if {x.name, y.name} == {"length", "F1"}:
            raise ParameterError("length and F1 both set the tube length: map one of them")
        for a in (x, y):
            if a.name in self.fixed or ({a.name, *self.fixed} >= {"length", "F1"}):
                raise ParameterError(f"{a.name} is an axis and --set fixes "
                                     f"{a.name if a.name in self.fixed else 'the tube length'}"
                                     ": drop it from --set")
        for name in (x.name, y.name, *self.fixed):
            self._check_name(name)
        if self.tube and not {x.name, y.name, *self.fixed} & {"length", "F1"}:
            raise ParameterError(f"--case {self.case} needs the tube length: an axis length= "
                                 "or F1=, or --set length=M (m)")

    def _check_name(self, name: str) -> None:
        if name in ("length", "F1") and not self.tube:
            raise ParameterError(f"{name} is the straight tube's: map it with --case "
                                 "(set1, set2); a bundled tract has a fixed length")
        if self.tube and name in GEOMETRY_PARAMETERS:
            raise ParameterError(f"{name} is set by the tube's geometry (A_o, A_m its inlet "
                                 "and mouth areas, C_iner and C_VT from its shape): map the "
                                 "length or F1 instead")

    def build(self, values: dict):
        """The model at ``values`` ({name: SI value}, the axes' and the fixed ones): a
        :class:`~casvoice.parameters.GlottisParameters` (glottis alone) or a
        :class:`~casvoice.coupled_model.CoupledModel`."""
        v = {**self.fixed, **values}
        glottis_names = {*GlottisParameters.names(), "physiological"}
        changes = {k: x for k, x in v.items() if k in glottis_names}
        if self.case is not None:
            ts = tube_set(self.case)
            length = v["length"] if "length" in v else quarter_wave_length(v["F1"],
                                                                           ts.glottis.c)
            model = tube_model(length, self.case, feedback=self.feedback,
                               n_elements=self.n_elements, glottis=changes)
            model = replace(model, glottis=asymmetric(model.glottis, v.get("Q"),
                                                      v.get("mass_ratio")))
        else:
            preset = get_preset(self.preset)
            g = preset.glottis if is_coupled(self.preset) else preset.parameters
            g = asymmetric(g.with_(**changes), v.get("Q"), v.get("mass_ratio"))
            if is_coupled(self.preset):
                model = replace(preset, glottis=g, feedback=self.feedback)
            elif self.tract is not None:
                model = CoupledModel(glottis=g, geometry=load(self.tract),
                                     feedback=self.feedback, n_elements=self.n_elements,
                                     name=f"{self.preset}+{self.tract}")
            else:
                return g
        return model.parameters if self.glottis_only else model


def quarter_wave_length(f1: float, c: float) -> float:
    """The length (m) of a closed–open tube whose first resonance is ``f1`` (Hz) at the
    speed of sound ``c`` (m/s): L = c/(4 F1)."""
    if not f1 > 0:
        raise ParameterError(f"F1 = {f1:g} Hz must be positive (the tube length is c/(4 F1))")
    return c / (4.0 * f1)


def asymmetric(params: GlottisParameters, Q: float | None = None,
               mass_ratio: float | None = None) -> GlottisParameters:
    """The glottis with its fold j = 2 (the "upper" fold of
    :class:`~casvoice.parameters.GlottisParameters`: m21, m22, m23, k21, k22) changed:

    mass_ratio : m2j = ratio · m1j (j = 1, 2, 3), applied first (1: equal masses)
    Q : the Steinecke–Herzel asymmetry (1995): the fold's masses m21, m22, m23 divided by Q
        and its springs k21, k22 multiplied by Q, so that its natural frequencies scale by Q
        (1: unchanged)

    None leaves the glottis as it is; a ratio that is not positive raises
    :class:`ParameterError`."""
    changes = {}
    for name, v in (("mass_ratio", mass_ratio), ("Q", Q)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} = {v:g} (1) must be a positive ratio (1: symmetric)")
    if mass_ratio is not None:
        changes.update({f"m2{j}": mass_ratio * getattr(params, f"m1{j}") for j in (1, 2, 3)})
    if Q is not None:
        for j in (1, 2, 3):
            m = changes.get(f"m2{j}", getattr(params, f"m2{j}"))
            changes[f"m2{j}"] = m / Q
        changes.update({f"k2{j}": Q * getattr(params, f"k2{j}") for j in (1, 2)})
    return params.with_(**changes) if changes else params


def map_regime(signal: str, lyapunov: float | None, spread: float | None) -> str:
    """The map's regime from the signal's (:data:`~casvoice.analysis.oscillation.REGIMES`)
    and λ ± spread (1/s; None: not computed): a signal that is not periodic
    (``irregular``, ``quasi-periodic``) is ``chaotic`` where λ > spread,
    ``quasi-periodic`` where |λ| ≤ spread, ``irregular`` where λ < −spread; a repeating
    signal (``periodic``, ``period-k``) is ``chaotic`` where λ > spread (module text)."""
    if lyapunov is None or signal not in ("irregular", "quasi-periodic", "periodic",
                                          "period-k"):
        return signal
    if lyapunov > spread:
        return "chaotic"
    if signal in ("periodic", "period-k"):
        return signal
    return "quasi-periodic" if abs(lyapunov) <= spread else "irregular"


# ---- the point task ----------------------------------------------------------------------
def map_point(x: float, y: float, *, model: dict, axes: list, transient: float = 0.3,
              window: float = WINDOW, dt: float = 2e-5, periods: int = MIN_PERIODS,
              start: dict | None = None, seeded_transient: float | None = None,
              keep_state: bool = False, tract_basis: str = "nodal") -> dict:
    """One point of a map (module docstring): ``x`` and ``y`` the values of the two
    ``axes`` (names; SI units) of ``model`` (a :meth:`MapModel.to_json` dict), run from its
    default initial state for ``transient`` s, or from ``start`` (a :meth:`RunState.to_json`
    dict) for ``seeded_transient`` s (default ``transient``), then for at least ``window`` s
    and :data:`MIN_PERIODS` periods (accurate scheme, step ``dt`` s; coupled, the tangent
    run of λ: also :data:`ALIGN_CROSSINGS` + ``periods`` cycles, in whole tangent chunks;
    ``tract_basis`` its tract's coordinates, as :func:`~casvoice.continuation.lyapunov.
    tangent_lyapunov`'s).

    Returns (JSON values; None where a quantity does not apply): ``x``, ``y``; ``regime``
    (:data:`MAP_REGIMES`), ``regime_k`` (the repeat k: 1 periodic, 2 … 8 period-k, else 0),
    ``regime_signal`` (the signal's regime alone); ``f0_hz`` (Hz: 1/the mean interval
    between openings where the glottis closes in every period, else from ΔW1; ``f0_source``
    says which), ``orbit_period_s`` (s: the whole orbit's, k/F0 of a periodic or period-k
    point), ``closes``, ``open_quotient`` (1), ``min_dW1`` (m), ``periods`` (whole periods
    in the window); ``lyapunov`` and ``lyapunov_spread`` (1/s), ``lyapunov_crossings``,
    ``section_level_m`` (m) and ``lyapunov_note`` (why λ is missing); ``F1`` and
    ``length`` (Hz, m: the tube's, with a case); with ``keep_state``, ``end_state`` (the
    window's end, which seeds the next point of a neighbour-seeded map).
    """
    spec = MapModel(**model)
    m = spec.build({axes[0]: x, axes[1]: y})
    state = None if start is None else RunState.from_json(start)
    if state is not None and seeded_transient is not None:
        transient = seeded_transient
    sim = simulate(m, duration=transient, dt=dt, scheme="accurate", state=state)
    first = analyse_oscillation(sim)
    cycle = 1.0 / first.f0_hz if math.isfinite(first.f0_hz) and first.f0_hz > 0 else None
    span = window
    if cycle:  # at least MIN_PERIODS periods, and the tangent run's (coupled)
        span = max(window, (MIN_PERIODS + 1.5) * cycle)
    start_state = sim.final_state
    lyap = note = level = win = None
    if isinstance(m, CoupledModel):
        # one tangent run is the window and gives λ (its nominal half is the accurate step):
        # ALIGN_CROSSINGS cycles to turn the vector, then `periods` (the window's span where
        # the transient has no cycle rate, a quarter of it to turn), in whole tangent chunks
        align = ALIGN_CROSSINGS * cycle if cycle else span / 4
        if cycle:
            span = max(span, align + periods * cycle)
        block = TANGENT_STEPS * dt
        span = math.ceil(span / block - 1e-9) * block
        try:
            lyap, win = tangent_window(m, start_state, span - align, dt=dt, align=align,
                                       scales=tangent_scales(sim, since=0.5), period=cycle,
                                       tract_basis=tract_basis)
        except DivergenceError:
            raise
        except CasvoiceError as exc:  # the point's regime and F0 stand without it
            note = f"no Lyapunov exponent: {exc}"
    if win is None:
        # whole chunks of the engine (2000 steps): it computes them whole anyway, and the
        # end state is then a snapshot (one between snapshots is replayed step by step,
        # interpreted: ~0.3 ms a coupled step)
        block = STEPS_INNER * N_OUTER * dt
        span = math.ceil(span / block - 1e-9) * block
        win = simulate(m, duration=span, dt=dt, scheme="accurate", state=start_state)
    pm = pulse_metrics(win, skip=0.0).to_dict()
    osc = analyse_oscillation(win, skip=0.0)
    closing = osc.closes and pm["f0_hz"] is not None
    f0 = pm["f0_hz"] if closing else osc.to_dict()["f0_hz"]
    out = {"x": float(x), "y": float(y)}
    if osc.regime == "steady":
        lyap, note = None, "steady: no oscillation, no Poincaré section"
    elif not isinstance(m, CoupledModel):
        eps = m.eps
        # the mid-range of ΔW1 above ε (where the folds close, their contact is below ε and
        # a level there would meet the switching surface), re-armed halfway down from it
        d = np.asarray(win.dW1, float)
        level = mid_level([max(float(d.min()), eps), float(d.max())])
        rearm = 0.5 * (level + max(float(d.min()), eps))
        try:
            lyap = section_lyapunov(m, start_state, level, rearm, dt=dt, periods=periods,
                                    max_return=MAX_RETURN_S)
        except CasvoiceError as exc:  # the point's regime and F0 stand without it
            note = f"no Lyapunov exponent: {exc}"
    lam = None if lyap is None else lyap.value
    spread = None if lyap is None else lyap.spread
    out.update(
        regime=map_regime(osc.regime, lam, spread),
        regime_k=int(osc.k),
        regime_signal=osc.regime,
        f0_hz=f0,
        f0_source=None if f0 is None else ("openings" if closing else "signal"),
        orbit_period_s=(osc.k / osc.f0_hz if osc.k >= 1 and math.isfinite(osc.f0_hz)
                        else None),
        closes=bool(osc.closes),
        open_quotient=pm["open_quotient"] if closing else None,
        min_dW1=float(osc.min_dW1) if math.isfinite(osc.min_dW1) else None,
        periods=int(pm["periods"]) if closing else len(osc.periods),
        lyapunov=lam,
        lyapunov_spread=spread,
        lyapunov_crossings=None if lyap is None else lyap.crossings,
        lyapunov_method=None if lyap is None else lyap.method,
        section_level_m=level,
        lyapunov_note=note,
    )
    if spec.tube and isinstance(m, CoupledModel):
        out.update(F1=_f1(m), length=float(m.geometry.length))
    if keep_state:
        out["end_state"] = win.final_state.to_json()
    return out


def neighbour_point(x: float, y: float, previous: dict | None = None, **settings) -> dict:
    """:func:`map_point` from the end state of the point that seeds it (``previous``, its
    result, :func:`grid_seeds`; the default initial state for the grid's first point)."""
    start = None if previous is None else previous["end_state"]
    return map_point(x, y, start=start, keep_state=True, **settings)


# ---- the map -----------------------------------------------------------------------------
@dataclass
class RegimeMap:
    """A finished (or resumed) map: its ``x`` and ``y`` :class:`Axis`, the ``model``, the
    seeding ``start_from``, the sweep underneath (``sweep``: every point's record, failed
    ones with their error), and the store's ``meta``."""

    #: The regimes a point can be in, in the order :meth:`grid` numbers them.
    REGIMES = MAP_REGIMES

    x: Axis
    y: Axis
    model: MapModel
    start_from: str
    sweep: SweepResult

    @property
    def points(self) -> list[dict]:
        """The results of the points that succeeded, row by row (y outer, x inner)."""
        return [p.result for p in self._ordered() if p.ok]

    @property
    def failed(self) -> list:
        """The failed points' records (``point``: x, y; ``error``: type, message)."""
        return [p for p in self._ordered() if not p.ok]

    @property
    def computed(self) -> int:
        return self.sweep.computed

    @property
    def meta(self) -> dict:
        return self.sweep.meta

    def _ordered(self):
        return sorted(self.sweep.points, key=lambda p: (p.point["y"], p.point["x"]))

    def grid(self, name: str) -> np.ndarray:
        """``result[name]`` on the grid, shape (y.count, x.count) (NaN where a point failed or
        the value is None; regimes as their index in :data:`MAP_REGIMES`)."""
        xs, ys = list(self.x.values()), list(self.y.values())
        out = np.full((len(ys), len(xs)), np.nan)
        for p in self.sweep.points:
            if not p.ok:
                continue
            v = p.result.get(name)
            if name == "regime":
                v = MAP_REGIMES.index(v)
            if v is not None:
                out[ys.index(p.point["y"]), xs.index(p.point["x"])] = v
        return out


def grid_points(x: Axis, y: Axis) -> list[dict]:
    """The points ``{"x", "y"}`` row by row (y outer, x inner)."""
    return [{"x": float(vx), "y": float(vy)} for vy in y.values() for vx in x.values()]


def grid_seeds(x: Axis, y: Axis) -> list[int | None]:
    """The seeds of a neighbour-seeded map, for :func:`grid_points`' order (``seeds`` of
    :func:`~casvoice.sweeps.run_sweep`): each point is seeded by its left neighbour, the
    first point of a row by the first point of the row below; the grid's first point is
    the root."""
    nx = x.count
    return [(k - 1 if k % nx else (k - nx if k else None)) for k in range(x.count * y.count)]


def rows_share_tract(model: MapModel, x: Axis, y: Axis) -> bool:
    """Whether a coupled map's rows (a row: ``x`` varies, ``y`` fixed) keep one tract: its
    arrays the same at both ends of the first row. Then the points' tangent runs step the
    tract in its eigenbasis (``tract_basis="auto"``), whose one eigendecomposition (24-39
    ms) a row's points share (:func:`casvoice.engines.modal_step.basis`); a map whose rows
    vary the tube (``--x length``) would pay it at every point, and stays nodal."""
    if not model.coupled:
        return False
    ends = [model.build({x.name: v, y.name: y.start}).system().arrays for v in (x.start, x.stop)]
    return all(np.array_equal(np.asarray(a, float), np.asarray(b, float))
               for a, b in zip(*ends))


def check_map(model: MapModel, x: Axis, y: Axis) -> None:
    """Everything checkable before work: the axes against the model, and the model at the
    grid's four corners (every bound is linear in each quantity, so a grid whose corners are
    valid is valid throughout): :class:`ParameterError` naming the quantity otherwise."""
    model.check_axes(x, y)
    for vx in (x.start, x.stop):
        for vy in (y.start, y.stop):
            try:
                m = model.build({x.name: vx, y.name: vy})
                (m if isinstance(m, GlottisParameters) else m.parameters).validated()
            except ParameterError as exc:
                raise ParameterError(f"the map's corner {x.name} = {vx:g} {x.unit}, {y.name} = "
                                     f"{vy:g} {y.unit}: {exc}") from None


def regime_map(model: MapModel, x: Axis, y: Axis, store=None, *,
               start_from: str = "independent", transient: float = 0.3,
               seeded_transient: float = SEEDED_TRANSIENT,
               window: float = WINDOW, dt: float = 2e-5, periods: int = MIN_PERIODS,
               workers: int | None = None, executor=None, retry_failed: bool = False,
               progress=None) -> RegimeMap:
    """The regime map of ``model`` (:class:`MapModel`) over the grid ``x`` × ``y``
    (:class:`Axis`), each point by :func:`map_point`, with
    :func:`casvoice.sweeps.run_sweep` (``store``, a .jsonl file, keeps and resumes it;
    ``workers``, ``executor``, ``retry_failed``, ``progress`` as there).

    start_from : ``"independent"`` (every point from the default initial state) or
        ``"neighbour"`` (each point from a grid neighbour's end state, :func:`grid_seeds`;
        the rows in parallel) — module docstring
    transient, window : s simulated before the analysis, and at least in it (which also
        spans :data:`MIN_PERIODS` periods); seeded_transient : s before the analysis of a
        point seeded by its neighbour; dt : the accurate scheme's step (s); periods :
        crossings of the Lyapunov estimate (at least :data:`MIN_PERIODS`)

    The store's header names the grid (both axes), the model, the seeding and the run
    settings: a rerun with any other is refused (:class:`~casvoice.errors.DataFileError`).
    Everything is checked before the store is opened (:func:`check_map`).
    """
    if start_from not in START_FROM:
        raise ParameterError(f"start_from = {start_from!r}: choose one of {START_FROM}")
    for name, v in (("transient", transient), ("seeded_transient", seeded_transient),
                    ("window", window), ("dt", dt)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} = {v!r} s must be a positive time")
    if not dt < min(transient, seeded_transient, window):
        raise ParameterError(f"dt = {dt:g} s must be shorter than the transients and the window")
    if isinstance(periods, bool) or not isinstance(periods, int) or periods < MIN_PERIODS:
        raise ParameterError(f"periods = {periods!r} must be a whole number of crossings, at "
                             f"least {MIN_PERIODS}")
    check_map(model, x, y)
    settings = dict(model=model.to_json(), axes=[x.name, y.name], transient=float(transient),
                    window=float(window), dt=float(dt), periods=int(periods))
    if start_from == "neighbour":  # (an independent map's header stays as it was)
        settings["seeded_transient"] = float(seeded_transient)
    meta = {"experiment": "regime_map", "x": x.to_json(), "y": y.to_json(),
            "start_from": start_from, **settings}
    # not in the header: the same discrete map either way, and fixed by the grid itself
    basis = {"tract_basis": "auto"} if rows_share_tract(model, x, y) else {}

    def prepare():
        """Compile (or load) the accurate scheme's chunk once, here, while the workers
        start (run_sweep hands it to them)."""
        if model.coupled:
            coupled_chunk_function("accurate", model.n_elements + 1)
            tangent_chunk_function(model.n_elements + 1, 1, modal=bool(basis))
            shifted_step_function(model.n_elements + 1)
        else:
            chunk_function("accurate")

    label = f"regime map [{model.describe()}]"
    points = grid_points(x, y)
    neighbour = start_from == "neighbour"
    res = run_sweep(functools.partial(neighbour_point if neighbour else map_point, **settings,
                                      **basis),
                    points, store, meta=meta, workers=workers, executor=executor,
                    retry_failed=retry_failed, progress=progress,
                    label=label + (" (neighbour)" if neighbour else ""),
                    seeds=grid_seeds(x, y) if neighbour else None, prepare=prepare)
    return RegimeMap(x, y, model, start_from, res)
