"""The straight-tube resonator experiment (spec §6; thesis Figs. 4.5–4.7): F0 against F1.

An uncurved tube whose inlet has the area A(0) of the realistic tract and which opens to
the realistic tract's mouth area A_m (:func:`casvoice.tract.expansion`; 3.5e-5 m² for the
bundled ``oe``) loads the glottis, with feedback. Its length tunes its lowest resonance F1.
Each length is an independent simulation from the default initial state; the first half of
the run (the transient) is discarded, and F0, the pulse shape and the mouth-pressure
spectrum are recorded against F1, with the same run's F0 without feedback beside it. The
question is what F0 does when F1 crosses F0, 2F0, 3F0.

F0 is taken from the opening events where the glottis closes in every period, and from the
signal (ΔW1) where it oscillates without closing, which narrow tubes allow
(:func:`casvoice.analysis.oscillation.analyse_oscillation`, which also labels the regime).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..analysis.metrics import pulse_metrics
from ..analysis.oscillation import analyse_oscillation
from ..analysis.spectra import spectrum
from ..coupled_model import CoupledModel
from ..engines import simulate
from ..engines.run import RunState
from ..errors import CasvoiceError, ParameterError
from ..parameters import GlottisParameters
from ..presets import get_preset
from ..sweeps import SweepResult, run_sweep
from ..tract.geometry import EXPANSION_INLET_LENGTH, SPEC_TUBE_MOUTH_AREA, expansion
from ..tract.resonances import first_resistive

if TYPE_CHECKING:
    from ..continuation.records import BranchRecords


@dataclass(frozen=True)
class TubeSet:
    """One set of the experiment: the glottis, the range of tube lengths (m) and the F1 (Hz)
    the thesis reports at the two ends of that range."""

    name: str
    description: str
    glottis: GlottisParameters
    lengths: tuple[float, float]
    thesis_f1: tuple[float, float]


def _sets() -> dict[str, TubeSet]:
    fb = get_preset("feedback").glottis  # b = 0.065 N s/m: the value with feedback (§8)
    damped = {k: fb.b11 for k in ("b11", "b12", "b21", "b22")}
    stiff = get_preset("glottis-stiff").parameters.with_(**damped)
    return {
        "set1": TubeSet("set1", "default glottis (k1 = 124, k2 = 69 N/m, b = 0.065 N s/m), "
                        "tubes 0.20 … 0.71 m", fb, (0.20, 0.71), (438.8, 123.2)),
        "set2": TubeSet("set2", "stiffer glottis k1 = 682, k2 = 379.5 N/m, g = 0.2 mm, "
                        "p_sub = 1800 Pa, tubes 0.16 … 0.50 m",
                        stiff, (0.16, 0.50), (560.0, 175.0)),
    }


TUBE_SETS: dict[str, TubeSet] = _sets()


def tube_set(name: str) -> TubeSet:
    try:
        return TUBE_SETS[name]
    except KeyError:
        raise ParameterError(f"unknown tube set {name!r}; choose one of {sorted(TUBE_SETS)}") from None


#: Glottis parameters the tube sets: :attr:`CoupledModel.parameters` takes A_o, A_m and
#: C_iner (and C_VT, its Hagen–Poiseuille loss) from the geometry, so an override of them
#: would be lost without a word; it is refused instead.
GEOMETRY_PARAMETERS = ("A_o", "A_m", "C_iner", "C_VT")


def glottis_overrides(set_name: str, glottis: dict | None = None) -> dict:
    """The overrides ``glottis`` ({name: value}, SI units, of
    :class:`~casvoice.parameters.GlottisParameters` fields; ``physiological`` too) of the
    glottis of ``set_name``, checked, in the form the stores' headers record: sorted by
    name, floats (``physiological`` a bool); ``{}`` for None or none.

    Raises :class:`ParameterError` naming an unknown parameter (with the known ones), one
    the tube sets (:data:`GEOMETRY_PARAMETERS`), or a value the glottis refuses (not a
    number, non-physical, above its physiological bound:
    :meth:`~casvoice.parameters.GlottisParameters.validated`).
    """
    ts = tube_set(set_name)
    if glottis is None:
        return {}
    if not isinstance(glottis, dict):
        raise ParameterError(f"glottis = {glottis!r} must be a dict {{name: value}} of glottis "
                             "parameters (SI units)")
    settable = [n for n in GlottisParameters.names() if n not in GEOMETRY_PARAMETERS]
    unknown = sorted(set(glottis) - {*GlottisParameters.names(), "physiological"}, key=str)
    if unknown:
        raise ParameterError(f"unknown glottis parameter(s) {unknown} to fix in {set_name}'s "
                             f"glottis; known: {', '.join(settable)}, physiological")
    taken = [n for n in GEOMETRY_PARAMETERS if n in glottis]
    if taken:
        raise ParameterError(
            f"{', '.join(taken)} cannot be fixed in {set_name}'s glottis: the tube sets them "
            "(A_o, A_m its inlet and mouth areas, C_iner its inertance, C_VT its viscous "
            "loss); change the tube instead (mouth_area, inlet_length: --mouth-area, "
            "--inlet-length)")
    ts.glottis.with_(**glottis)  # the values: numbers, physical, within their bounds
    return {k: bool(v) if k == "physiological" else float(v) for k, v in sorted(glottis.items())}


def tube_model(length: float, set_name: str = "set1", *, feedback: bool = True,
               n_elements: int = 100, mouth_area: float = SPEC_TUBE_MOUTH_AREA,
               inlet_length: float = EXPANSION_INLET_LENGTH,
               glottis: dict | None = None) -> CoupledModel:
    """The coupled model of one tube: the set's glottis (with the overrides ``glottis``,
    {name: SI value}: :func:`glottis_overrides`), the spec's tube of ``length`` (m; inlet
    A(0) over ``inlet_length``, then ``mouth_area``, m²), N = ``n_elements``."""
    if not length > inlet_length:
        raise ParameterError(f"tube length {length:g} m must exceed its inlet "
                             f"(inlet_length = {inlet_length:g} m)")
    ts = tube_set(set_name)
    overrides = glottis_overrides(set_name, glottis)
    geometry = expansion(length, mouth_area=mouth_area, inlet_length=inlet_length)
    return CoupledModel(glottis=ts.glottis.with_(**overrides) if overrides else ts.glottis,
                        geometry=geometry, feedback=feedback, n_elements=n_elements,
                        name=f"{set_name}-{length:g}m")


def _f1(model: CoupledModel) -> float:
    """F1 of the model's tube (Hz; Dirichlet mouth, as Table 3.1) in the model's air (the
    glottis' rho and c, which the tract's FEM takes too): its assembled tract's, computed
    once per model."""
    return model.tract_f1_hz()


#: What ``continue_tube_orbits`` can continue in: the tube length or a glottis parameter.
CONTINUATION_PARAMETERS = ("length", *GlottisParameters.names())


def tube_family_maker(set_name: str, parameter: str = "length", length: float | None = None,
                      *, mouth_area: float = SPEC_TUBE_MOUTH_AREA,
                      inlet_length: float = EXPANSION_INLET_LENGTH, n_elements: int = 100,
                      glottis: dict | None = None):
    """``make(mu) -> CoupledModel``: the straight-tube model of ``set_name`` (its glottis
    with the overrides ``glottis``, {name: SI value}: :func:`glottis_overrides`) as a
    function of the continuation parameter (the tube length in m, or a glottis
    ``parameter`` at the fixed tube ``length``, which ``glottis`` must then not fix); what
    :class:`~casvoice.continuation.coupled_branch.CoupledFamily` takes."""
    if parameter in GEOMETRY_PARAMETERS:
        raise ParameterError(
            f"{parameter} is set by the tube's geometry (A_o, A_m its inlet and mouth areas, "
            "C_iner and C_VT from its shape): continue in the length, or change the tube "
            "(mouth_area, inlet_length)")
    if parameter not in CONTINUATION_PARAMETERS:
        raise ParameterError(f"unknown parameter {parameter!r}; choose length or one of "
                             f"{GlottisParameters.names()}")
    overrides = glottis_overrides(set_name, glottis)  # a clear error for an unknown set too
    if parameter in overrides:
        raise ParameterError(
            f"{parameter} is the continuation parameter, and the glottis overrides fix it too "
            f"({parameter} = {overrides[parameter]:g}): drop it from the overrides (--set), "
            "the continuation sets it")
    shape = {"set_name": set_name, "mouth_area": mouth_area, "inlet_length": inlet_length,
             "n_elements": n_elements, "glottis": overrides}
    if parameter == "length":
        if length is not None:
            raise ParameterError("the tube length is the continuation parameter: drop length=")

        def make(mu):
            return tube_model(mu, **shape)
    else:
        if length is None:
            raise ParameterError(f"continuing in {parameter} needs the tube length (length=, m)")
        base = tube_model(length, **shape)

        def make(mu):
            return base.with_(**{parameter: mu})
    return make


def continue_tube_orbits(set_name: str, start: float, stop: float, *,
                         parameter: str = "length", length: float | None = None,
                         mouth_area: float = SPEC_TUBE_MOUTH_AREA,
                         inlet_length: float = EXPANSION_INLET_LENGTH, n_elements: int = 100,
                         glottis: dict | None = None, **settings):
    """The branch of periodic orbits of a straight-tube model (issue 9 §5): in the tube
    length from ``start`` to ``stop`` (m), or in a glottis ``parameter`` (its SI units) at the
    fixed tube ``length``; ``glottis``, overrides of the set's glottis ({name: SI value},
    :func:`tube_family_maker`). ``settings`` go to
    :func:`casvoice.continuation.coupled_branch.continue_coupled_orbits` (``ds``, ``dt``,
    ``on_point``, ``restart``, ...). Returns ``(branch, family)`` as that function does."""
    from ..continuation.coupled_branch import continue_coupled_orbits

    make = tube_family_maker(set_name, parameter, length, mouth_area=mouth_area,
                             inlet_length=inlet_length, n_elements=n_elements, glottis=glottis)
    return continue_coupled_orbits(make, start, stop, name=parameter, **settings)


def continue_tube_branch(set_name: str, start: float, stop: float, *,
                         parameter: str = "length", length: float | None = None,
                         mouth_area: float = SPEC_TUBE_MOUTH_AREA,
                         inlet_length: float = EXPANSION_INLET_LENGTH, n_elements: int = 100,
                         glottis: dict | None = None,
                         level: float | None = None, ds: float = 0.02, ds_max: float = 0.05,
                         max_steps: int = 200, doubled: bool = False,
                         store=None) -> BranchRecords:
    """:func:`continue_tube_orbits` (``glottis``: overrides of the set's glottis, {name: SI
    value}) with its rows (:mod:`casvoice.continuation.records`:
    each with the tube's ``length``, m, its ``F1``, Hz, Dirichlet mouth, its ``periods_s``
    and ``branch``) appended to ``store`` (a
    :class:`~casvoice.continuation.branch_store.BranchStore` of this problem, or None) as
    they are found, and resumed from it.

    doubled : also switch onto the period-2 branch at each period doubling of the period-1
        branch and continue it within [start, stop]
        (:func:`~casvoice.continuation.coupled_branch.continue_doubled_orbits`; its rows'
        ``branch`` is "period-2 from MU", F0 = 2/(T1 + T2) and the multipliers are P∘P's);
        a doubling where no doubled orbit is found is reported in
        :attr:`~casvoice.continuation.records.BranchRecords.doubled`, and the next tried.
    """
    from ..continuation.arclength import Event, Point, Restart
    from ..continuation.coupled_branch import (
        CoupledFamily,
        CoupledRestart,
        continue_doubled_orbits,
    )
    from ..continuation.records import (
        PERIOD_1,
        BranchRecords,
        orbit_record,
        record_stop,
        stored_amplitudes,
    )

    shape = {"mouth_area": mouth_area, "inlet_length": inlet_length, "glottis": glottis}
    make = tube_family_maker(set_name, parameter, length, n_elements=n_elements, **shape)
    f1_cache: dict = {}

    def f1_of(tube_length):
        if tube_length not in f1_cache:
            model = tube_model(tube_length, set_name, n_elements=n_elements, **shape)
            f1_cache[tube_length] = _f1(model)
        return f1_cache[tube_length]

    rows: list = []

    def recorder(name):
        def on_point(pt, fam):
            m = fam.map(pt.x, pt.mu)
            eps = fam.section(pt.mu).params.eps
            periods, lowest = [m.period], m.min_dW1
            if name != PERIOD_1:  # a point of P∘P: its second period too
                m2 = fam.map(m.s1, pt.mu, False)
                periods, lowest = [m.period, m2.period], min(m.min_dW1, m2.min_dW1)
            tube_length = float(pt.mu) if parameter == "length" else length
            section = {"level": fam.level, "rearm": fam.rearm, "relevels": fam.relevels,
                       "steps_before": fam.steps_before}
            row = orbit_record(pt, periods, lowest, eps, section, branch=name,
                               fields={"length": tube_length, "F1": f1_of(tube_length)})
            rows.append(row)
            if store is not None:
                store.add_point(name, row)
        return on_point

    plan = None if store is None else store.plan(PERIOD_1, start, stop)
    rows += [] if plan is None else plan.rows
    resumed = len(rows)
    if plan is not None and plan.done:
        stopped, message = plan.stopped, plan.message
        rec = next(r for r in reversed(rows) if r.get("restart"))["restart"]
        fam = CoupledFamily(make, rec["level"], rec["rearm"], relevels=rec["relevels"],
                            steps_before=rec["steps_before"])
    else:
        restart, amplitudes = None, []
        if plan is not None and plan.restart is not None:
            rec = plan.restart
            restart = CoupledRestart(Restart.from_json(rec), rec["level"], rec["rearm"],
                                     rec["relevels"], rec["steps_before"])
            store.expect(PERIOD_1, plan.pending)
            families: dict = {}

            def orbit_map(r):  # the stored orbit on its own section
                key = (r["restart"]["level"], r["restart"]["rearm"])
                if key not in families:
                    families[key] = CoupledFamily(make, *key)
                return families[key].map(np.asarray(r["x"], float), r["value"], False)

            amplitudes = stored_amplitudes(plan.rows, orbit_map)
        branch, fam = continue_tube_orbits(
            set_name, start, stop, parameter=parameter, length=length, n_elements=n_elements,
            **shape, level=level, ds=ds, ds_max=ds_max, max_steps=max_steps,
            on_point=recorder(PERIOD_1), restart=restart, amplitudes=amplitudes)
        stopped, message = branch.stopped, branch.message
        record_stop(store, PERIOD_1, stopped, message)
    switched: list[dict] = []
    if doubled and stopped != "interrupted":
        for r in [r for r in rows if r["label"] == "period-doubling"]:
            name = f"period-2 from {r['value']:.6g}"
            plan2 = None if store is None else store.plan_free(name, start, stop)
            got = [] if plan2 is None else list(plan2.rows)
            resumed += len(got)
            rows.extend(got)
            if plan2 is not None and plan2.done:
                switched.append({"from": r["value"], "stopped": plan2.stopped,
                                 "message": plan2.message})
                continue
            restart2 = None
            if plan2 is not None and plan2.restart is not None:
                restart2 = Restart.from_json(plan2.restart)
                store.expect(name, plan2.pending)
            # the switch needs only the located point: its state and parameter
            x = np.asarray(r["x"], float)
            pt = Point(x=x, mu=r["value"], tangent=np.zeros(x.size + 1), multipliers=None,
                       stable=None, s=0.0, label="period-doubling")
            event = Event("period-doubling", r["value"], pt, 0.0, (r["value"], r["value"]))
            try:
                b2 = continue_doubled_orbits(fam, event, (start, stop), max_steps=max_steps,
                                             on_point=recorder(name), restart=restart2)
            except CasvoiceError as exc:  # no doubled orbit found there: say so, go on
                switched.append({"from": r["value"], "stopped": "error", "message": str(exc)})
                record_stop(store, name, "error", str(exc))
                continue
            switched.append({"from": r["value"], "stopped": b2.stopped,
                             "message": b2.message})
            record_stop(store, name, b2.stopped, b2.message)
            if b2.stopped == "interrupted":
                stopped, message = "interrupted", b2.message
                break
    return BranchRecords(rows, stopped, message, fam.level, resumed, switched,
                         event_fields=("length", "F1", "f0_hz", "branch"))


def tube_point(
    length: float,
    set_name: str = "set1",
    duration: float = 0.6,
    dt: float = 2e-5,
    scheme: str = "accurate",
    n_elements: int = 100,
    feedback: bool = True,
    mouth_area: float = SPEC_TUBE_MOUTH_AREA,
    inlet_length: float = EXPANSION_INLET_LENGTH,
    spectrum_max_hz: float = 4000.0,
    spectrum_step_hz: float = 10.0,
    start: dict | None = None,
    glottis: dict | None = None,
) -> dict:
    """One run of the experiment: the tube of ``length`` (m), ``mouth_area`` (m²) and
    ``inlet_length`` (m) on the set's glottis (with the overrides ``glottis``, {name: SI
    value}: :func:`glottis_overrides`), from the default initial state with the tract
    at rest, or from ``start`` (a :meth:`~casvoice.engines.results.RunState.to_json` dict: the
    end of another run, whose tract state is mapped onto this tube).

    Returns (all JSON values): ``length``, ``mouth_area``, ``inlet_length``; ``F1`` (Hz,
    Dirichlet mouth, as Table 3.1), ``F1_resistive`` and ``B1_resistive`` (Hz, frequency and
    bandwidth with the resistive mouth); over the second half of the run: ``f0_hz`` (Hz;
    ``f0_source`` says whether from the openings, or from the signal where the glottis does
    not close in every period), ``closes``, ``min_dW1`` (m), ``regime`` and ``regime_k``
    (:func:`~casvoice.analysis.oscillation.analyse_oscillation`), the pulse metrics
    (``open_quotient``, ``mean_flow_lps``, ``peak_flow_lps``, ``pulse_skew``, ``periods``:
    None without closure); ``period_spread``, the relative standard deviation of the
    periods (≈ 0 for a periodic oscillation); ``f0_feedforward_hz``, F0 of the same
    glottis and tube without feedback (the tube then enters only through the lumped
    constants, so it is the glottis engine with them: it separates their effect from the
    resonance's), with its ``regime_feedforward`` and ``regime_feedforward_k``; and ``spectrum_db``, the mouth-pressure power spectrum of that half (dB
    re its maximum; the maximum of the periodogram in each cell, −300 where a cell is empty
    or zero) at 0, ``spectrum_step_hz``, … ``spectrum_max_hz``; ``end_state``, the run's
    whole carried state at its end (JSON), from which the next tube of a carried sweep starts.
    """
    model = tube_model(length, set_name, feedback=feedback, n_elements=n_elements,
                       mouth_area=mouth_area, inlet_length=inlet_length, glottis=glottis)
    state = None if start is None else RunState.from_json(start)
    sim = simulate(model, duration=duration, dt=dt, scheme=scheme, state=state)
    t0 = sim.t[0]
    skip = duration / 2  # from the run's start
    m = pulse_metrics(sim, skip=skip).to_dict()
    osc = analyse_oscillation(sim, skip=skip)
    closing = osc.closes and m["f0_hz"] is not None
    f0 = m["f0_hz"] if closing else osc.to_dict()["f0_hz"]
    ff = simulate(model.parameters, duration=duration, dt=dt, scheme=scheme,
                  x0=model.initial_state)
    f0_ff, osc_ff = _f0_of(ff, skip)
    f, level = spectrum(sim.t - t0, sim.p_mouth, dt, skip=skip)
    grid = np.arange(0.0, spectrum_max_hz + spectrum_step_hz / 2, spectrum_step_hz)
    # the maximum of the periodogram over each grid cell: harmonics are never missed
    edges = np.concatenate([grid - spectrum_step_hz / 2, [grid[-1] + spectrum_step_hz / 2]])
    cells = np.searchsorted(edges, f, side="right") - 1
    spec = np.full(len(grid), -np.inf)
    inside = (cells >= 0) & (cells < len(grid))
    np.maximum.at(spec, cells[inside], level[inside])
    f1_res, b1_res = first_resistive(sim.system)
    spread = osc.spread
    return {
        "length": float(length),
        "mouth_area": float(mouth_area),
        "inlet_length": float(inlet_length),
        "F1": _f1(model),
        "F1_resistive": f1_res,
        "B1_resistive": b1_res,
        "f0_hz": f0,
        "f0_source": "openings" if closing else "signal",
        "closes": bool(osc.closes),
        "min_dW1": float(osc.min_dW1),
        "regime": osc.regime,
        "regime_k": int(osc.k),
        **{k: (m[k] if closing else None) for k in ("open_quotient", "mean_flow_lps",
                                                      "peak_flow_lps", "pulse_skew")},
        "periods": int(m["periods"]) if closing else len(osc.periods),
        "period_spread": None if math.isnan(spread) else float(spread),
        "f0_feedforward_hz": f0_ff,
        "regime_feedforward": osc_ff.regime,
        "regime_feedforward_k": int(osc_ff.k),
        "sim_wall_s": sim.wall_s,
        "spectrum_db": [round(float(v), 2) if np.isfinite(v) else -300.0 for v in spec],
        "end_state": sim.final_state.to_json(),
    }


def carried_point(length: float, previous: dict | None = None, **settings) -> dict:
    """:func:`tube_point` started from the end of the previous point of a chained sweep
    (``previous``, its result), or from the default initial state for the first."""
    start = None if previous is None else previous["end_state"]
    return tube_point(length, start=start, **settings)


def _f0_of(sim, skip: float):
    """F0 (Hz) from the openings where the glottis closes in every period, else from the
    signal (None where it does not oscillate), and the run's
    :class:`~casvoice.analysis.oscillation.Oscillation`."""
    osc = analyse_oscillation(sim, skip=skip)
    f0 = pulse_metrics(sim, skip=skip).to_dict()["f0_hz"]
    if osc.closes and f0 is not None:
        return f0, osc
    return osc.to_dict()["f0_hz"], osc


def lengths_for(set_name: str, count: int | None = None) -> np.ndarray:
    """The set's lengths (m): ``count`` evenly spaced over its range (default 1 cm apart)."""
    lo, hi = tube_set(set_name).lengths
    n = int(round((hi - lo) / 0.01)) + 1 if count is None else int(count)
    if n < 1:
        raise ParameterError(f"count = {count} must be at least 1")
    return np.round(np.linspace(lo, hi, n), 6)


def straight_tube_sweep(
    set_name: str = "set1",
    lengths=None,
    store=None,
    *,
    duration: float = 0.6,
    dt: float = 2e-5,
    scheme: str = "accurate",
    n_elements: int = 100,
    feedback: bool = True,
    mouth_area: float = SPEC_TUBE_MOUTH_AREA,
    inlet_length: float = EXPANSION_INLET_LENGTH,
    glottis: dict | None = None,
    mode: str = "independent",
    workers: int | None = None,
    executor=None,
    retry_failed: bool = False,
    progress=None,
) -> SweepResult:
    """Run the experiment over ``lengths`` (m; default :func:`lengths_for`) with
    :func:`casvoice.sweeps.run_sweep`; ``store`` (a .jsonl file) keeps and resumes it.

    The default scheme is ``accurate``: with these tubes the glottis closes by more than ε in
    one 20 µs step (the thesis scheme's step condition fails, e.g. at 0.30 m on set 1), and
    the accurate scheme, which locates the switch inside the step, costs the same.
    mode : ``"independent"`` (every tube from the default initial state, on a process pool)
        or ``"carry"`` (the tubes in the order given, each from the whole end state of the
        one before: glottis, flow, mode and tract, so that hysteresis shows; resumable, a
        resumed chain continues from the last stored point's end state). The order of a
        carried sweep is part of its identity.
    glottis : overrides of the set's glottis ({name: SI value}, e.g. ``{"p_sub": 900}``:
        :func:`glottis_overrides`), checked before anything runs or is written
    progress : the display (:func:`casvoice.sweeps.run_sweep`'s): none by default

    The run settings, the tube's ``mouth_area`` and ``inlet_length`` among them, go into the
    store's header (the glottis overrides as ``"glottis"``, only when there are some: the
    files written before they existed keep their header and resume), so a rerun with other
    settings, another tube or other overrides is refused instead of mixed in. The compiled
    steps are built (or loaded) once here, while the workers start, and handed to them
    (:func:`casvoice.sweeps.run_sweep`'s ``prepare``).
    """
    overrides = glottis_overrides(set_name, glottis)
    if mode not in SWEEP_MODES:
        raise ParameterError(f"mode = {mode!r}: choose one of {SWEEP_MODES}")
    lengths = lengths_for(set_name) if lengths is None else np.asarray(lengths, float)
    settings = dict(set_name=set_name, duration=float(duration), dt=float(dt), scheme=scheme,
                    n_elements=int(n_elements), feedback=bool(feedback),
                    mouth_area=float(mouth_area), inlet_length=float(inlet_length))
    if overrides:  # only then in the header: a store written without them still resumes
        settings["glottis"] = overrides
    def prepare():
        """Compile (or load) the coupled chunk and the feed-forward twin's glottis chunk
        once, here, while the workers start: they then load them, handed down, and never
        compile concurrently."""
        from ..engines.coupled import chunk_function
        from ..engines.run import chunk_function as glottis_chunk_function

        chunk_function(scheme, n_elements + 1)
        glottis_chunk_function(scheme)

    points = [{"length": float(v)} for v in lengths]
    meta = {"experiment": "straight_tube", **settings}
    if mode == "carry":
        meta.update(mode="carry", order=[p["length"] for p in points])
        return run_sweep(functools.partial(carried_point, **settings), points, store,
                         meta=meta, retry_failed=retry_failed, progress=progress,
                         label=f"straight tube [{set_name}, carried]", chain=True,
                         prepare=prepare)
    return run_sweep(functools.partial(tube_point, **settings), points, store, meta=meta,
                     workers=workers, executor=executor, retry_failed=retry_failed,
                     progress=progress, label=f"straight tube [{set_name}]", prepare=prepare)


#: How a sweep starts each tube: from the default state, or from the previous tube's end.
SWEEP_MODES = ("independent", "carry")

#: F0 counts as locked onto the tube's resonance within this of F1 (relative) ...
LOCK_RTOL = 0.05


def lock_in_range(result, rtol: float = LOCK_RTOL) -> dict | None:
    """Where F0 is locked onto F1: the longest run of consecutive points (by F1) where F0 is
    within ``rtol`` of F1 and closer to F1 than to the same tube's F0 without feedback (so a
    glottis whose own F0 happens to lie near F1 does not count). Returns ``{"F1_low",
    "F1_high", "points", "f0_low", "f0_high"}`` (Hz; the F1 where the lock ends on either
    side, and F0 there), or None if no point is locked. ``result``: a sweep result or its
    result dicts."""
    rows = [p.result for p in result.points if p.ok] if hasattr(result, "points") else result
    rows = sorted((r for r in rows if r.get("f0_hz") is not None), key=lambda r: r["F1"])
    best, run = [], []
    for r in rows:
        f0, f1, ff = r["f0_hz"], r["F1"], r.get("f0_feedforward_hz")
        if abs(f0 / f1 - 1) < rtol and (ff is None or abs(f0 - f1) < abs(f0 - ff)):
            run.append(r)
            if len(run) > len(best):
                best = list(run)
        else:
            run = []
    if not best:
        return None
    return {"F1_low": best[0]["F1"], "F1_high": best[-1]["F1"], "points": len(best),
            "f0_low": best[0]["f0_hz"], "f0_high": best[-1]["f0_hz"]}
