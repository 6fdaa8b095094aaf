"""The records of a continued branch: one row per orbit, as ``casvoice continue`` prints it
and its branch file (:mod:`.branch_store`) keeps it, and the runs that fill that file as
they go and resume from it.

A row (:func:`orbit_record`; JSON values only) has ``value`` (the parameter, its SI unit),
``f0_hz`` (Hz: 1/T, or 2/(T1 + T2) on a doubled branch), ``stable``, ``closes`` (whether
ΔW1 reaches ε on the orbit), ``min_dW1`` (m), ``multipliers_abs`` (the six largest
|Floquet multipliers|), ``regime`` ("periodic", "periodic-no-closure" or "period-2"),
``label`` (the event located there, or None), and for the store ``converged``, ``x`` (the
orbit's point on the section) and ``restart`` (what a rerun goes on from: the
:class:`~.arclength.Restart` and the section's ``level``, m, and for the coupled model its
``rearm``, m, ``relevels`` and ``steps_before``; None on an event point inside a step).
Rows of the coupled model also have the fields their model adds after ``value`` (the tube's
``length``, m, and ``F1``, Hz), ``periods_s`` (s; two on a doubled branch) and ``branch``.

:func:`continue_level_branch` runs the glottis' branch (:func:`.level_section.
continue_level_orbits`) with its store; the straight tube's is
:func:`casvoice.experiments.straight_tube.continue_tube_branch`. Both return a
:class:`BranchRecords`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import level_section as LS
from .arclength import ContinuationError, Restart
from .branch_store import printed

#: The name of the period-1 branch in the rows and the store (doubled branches:
#: "period-2 from MU").
PERIOD_1 = "period-1"


def orbit_record(point, periods, min_dW1: float, eps: float, section: dict, *,
                 fields: dict | None = None, branch: str | None = None) -> dict:
    """The row of one branch point (module text).

    point : the :class:`~.arclength.Point`; periods : its orbit's return times (s), one, or
        two for a point of P∘P; min_dW1 : the lowest ΔW1 over them (m); eps : the closure
        threshold ε (m); section : what a restart needs besides the point (``level``, m, ...)
    fields : the model's own fields, after ``value`` (the tube's ``length`` and ``F1``);
        branch : the branch's name, for the coupled model's rows (with ``periods_s``)
    """
    closes = bool(min_dW1 <= eps)
    row = {"value": float(point.mu), **(fields or {})}
    row["f0_hz"] = len(periods) / sum(periods)
    row["stable"] = bool(point.stable)
    row["closes"] = closes
    row["min_dW1"] = min_dW1
    row["multipliers_abs"] = [float(a) for a in np.abs(point.multipliers[:6])]
    row["regime"] = ("periodic" if closes else "periodic-no-closure") if len(periods) == 1 \
        else "period-2"
    if branch is not None:
        row["periods_s"] = list(periods)
        row["branch"] = branch
    restart = point.restart
    row.update(label=point.label, converged=point.converged, x=[float(v) for v in point.x],
               restart=None if restart is None else {**restart.to_json(), **section})
    return row


def branch_events(rows: list[dict], fields: tuple[str, ...] = ()) -> list[dict]:
    """The located events, from the labelled rows: ``type``, ``value``, ``converged`` (False
    where the location missed its tolerance), then the rows' ``fields``."""
    return [{"type": r["label"], "value": r["value"], "converged": r.get("converged") is not False,
             **{k: r[k] for k in fields}} for r in rows if r.get("label")]


@dataclass
class BranchRecords:
    """A run of a branch and its store: ``rows`` (the stored rows, those read back first),
    ``stopped`` and ``message`` (how the period-1 branch ended, as
    :attr:`~.arclength.Branch.stopped`), ``level`` (m, the section's), ``resumed`` (the rows
    read from the store), ``doubled`` (per period doubling switched at: ``from``,
    ``stopped``, ``message``) and ``event_fields`` (the row fields each event repeats)."""

    rows: list[dict]
    stopped: str
    message: str
    level: float
    resumed: int = 0
    doubled: list[dict] = field(default_factory=list)
    event_fields: tuple[str, ...] = ()

    def points(self) -> list[dict]:
        """The rows without the store's own keys (what ``--json`` prints)."""
        return [printed(r) for r in self.rows]

    def events(self) -> list[dict]:
        """:func:`branch_events` of the rows."""
        return branch_events(self.rows, self.event_fields)

    def branch_rows(self, name: str = PERIOD_1) -> list[dict]:
        """The rows of one branch (rows without a ``branch`` are the period-1 branch's)."""
        return [r for r in self.rows if r.get("branch", PERIOD_1) == name]


def stored_amplitudes(rows: list[dict], orbit_map) -> list[tuple[float, float]]:
    """(value, max − min ΔW1 in m) of the stored rows a step went on from (those with a
    ``restart``), by ``orbit_map(row)`` (the map of the row's orbit on its section): what a
    resumed branch's Hopf test (:class:`~.ends.HopfWatch`) saw before the break."""
    out = []
    for r in rows:
        if r.get("restart"):
            m = orbit_map(r)
            out.append((float(r["value"]), float(m.max_dW1 - m.min_dW1)))
    return out


def record_stop(store, name: str, stopped: str, message: str) -> None:
    """Record in ``store`` (None: none) how a run of branch ``name`` ended, at its last
    point to go on from; not an interruption, which a rerun resumes."""
    if store is not None and stopped != "interrupted":
        last = next((r["value"] for r in reversed(store.points(name)) if r.get("restart")),
                    None)
        store.add_stop(name, stopped, message, last)


def continue_level_branch(parameter: str, start: float, stop: float, params, *,
                          level: float | None = None, ds: float = 0.05, ds_max: float = 0.2,
                          max_steps: int = 200, store=None) -> BranchRecords:
    """The glottis' branch of periodic orbits on the level section in ``parameter`` from
    ``start`` towards ``stop`` (its SI units), for ``params`` (the other parameters), with
    its rows (module text) appended to ``store`` (a :class:`~.branch_store.BranchStore` of
    this problem, or None) as they are found and resumed from it.

    level : the section level (m); default the mid-range of ΔW1 of a 0.3 s run at ``start``
        (:func:`.level_section.start_on_level`), fixed before the continuation so that every
        row has it; ds, ds_max, max_steps : as
        :func:`.level_section.continue_level_orbits`
    """

    eps = params.eps
    plan = None if store is None else store.plan(PERIOD_1, start, stop)
    # the glottis' rows name no branch (it has one): the store's name of it is not theirs
    rows = [] if plan is None else [{k: v for k, v in r.items() if k != "branch"}
                                    for r in plan.rows]
    resumed = len(rows)
    if plan is not None and plan.done:
        level = next(r["restart"]["level"] for r in reversed(rows) if r.get("restart"))
        return BranchRecords(rows, plan.stopped, plan.message, level, resumed)
    restart, amplitudes = None, []
    if plan is not None and plan.restart is not None:
        restart = Restart.from_json(plan.restart)
        level = plan.restart["level"]
        store.expect(PERIOD_1, plan.pending)
        amplitudes = stored_amplitudes(rows, lambda r: LS.level_map(
            np.asarray(r["x"], float), params.with_(**{parameter: r["value"]}),
            r["restart"]["level"]))
    elif level is None:
        _, level = LS.start_on_level(params.with_(**{parameter: start}), dt=2e-5, settle=0.3)

    def on_point(pt):
        orbit = pt.orbit  # on the level the branch was on there (it moves it where needed)
        section = {"level": orbit.level}
        if orbit.steps_before:  # on a later level: where a restart goes on counting
            section["steps_before"] = orbit.steps_before
        row = orbit_record(pt, [orbit.period], orbit.min_dW1, eps, section)
        rows.append(row)
        if store is not None:
            store.add_point(PERIOD_1, row)

    try:
        branch, level = LS.continue_level_orbits(
            parameter, start, stop, params, level=level, ds=ds, ds_max=ds_max,
            max_steps=max_steps, on_point=on_point, restart=restart, amplitudes=amplitudes,
            steps_before=0 if restart is None else plan.restart.get("steps_before", 0))
    except ContinuationError as exc:
        if restart is None:  # the start: no branch there
            raise
        # the stored point to go on from cannot be evaluated: the branch ends there, its
        # points kept (a stop, not a usage error)
        record_stop(store, PERIOD_1, "error", str(exc))
        return BranchRecords(rows, "error", str(exc), level, resumed)
    record_stop(store, PERIOD_1, branch.stopped, branch.message)
    return BranchRecords(rows, branch.stopped, branch.message, level, resumed)
