"""The curves that bound a regime map's regions (issue 19 item 3): ``casvoice map ...
--curves``.

:func:`bounding_curves` follows the coupled model's periodic orbit along one axis of the map
at a fixed value of the other (:func:`~casvoice.continuation.coupled_branch.
continue_coupled_orbits`, the one-parameter branch of ``casvoice continue``), and continues
each grazing, fold, period doubling and torus (Neimark–Sacker) it locates in both of the
map's parameters
(:func:`~casvoice.continuation.bifurcation_curves.coupled_curve`: the orbit's equations and
the bifurcation's condition, on the branch's own section), across the map's rectangle. The
curves' states lie on that section, so they are continued on the level and re-arm of the
branch segment their event was found on.

Units: the map's axes' (SI). The arclength of a curve is measured with each parameter scaled
by its axis' span, so ``ds = 0.02`` is a fiftieth of the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..continuation.bifurcation_curves import CURVE_TYPES, Curve, CurveError, coupled_curve
from ..continuation.coupled_branch import continue_coupled_orbits
from ..errors import CasvoiceError, ParameterError
from .regime_map import Axis, MapModel

#: Relative distance within which an event of the one-parameter branch is taken to lie on a
#: curve already continued (the curve's own crossing of the branch's line, located there):
#: the agreement the curves reach with the branch's own events (5.3e-5 for set 2's grazing,
#: whose branch locates it on another refinement of ΔW1's minimum; 1e-6 or better for the
#: multiplier events), with a margin.
SAME_EVENT = 1e-4
#: The tolerance (the map's spans' share) a curve whose start stagnates above the default is
#: solved to instead: 1e-5 of set 1's map of 0.10 m of tube is 1 µm.
STAGNANT_TOL = 1e-5
#: The longest repeat of the orbits whose curves are continued (``--curves-period``).
MAX_RETURNS = 4


@dataclass
class MapCurves:
    """The bounding curves of a map (:func:`bounding_curves`).

    curves : the :class:`~casvoice.continuation.bifurcation_curves.Curve` s, in the order of
        their start events along the branch
    along, at : the one-parameter branch's axis name and the other axis' fixed value (SI)
    period, start : the orbits' repeat k and the branch's start along ``along`` (SI)
    branch_stopped, branch_message : how that branch ended (:class:`~casvoice.continuation.
        arclength.Branch` ``stopped`` values; a branch started inside the axis runs both
        ways: both ends, joined by "; ")
    events : the branch's located events [{"type", "value", "used"}]: ``used`` is False for
        an event already on an earlier curve (or of a type not asked for)
    failed : the curves that did not start [{"type", "start": [x, y], "message"}]
    """

    along: str
    at: float
    curves: list = field(default_factory=list)
    branch_stopped: str = ""
    branch_message: str = ""
    events: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    period: int = 1
    start: float = math.nan

    def to_json(self) -> list:
        """The contract's ``curves`` list."""
        return [c.to_json() for c in self.curves]

    def summary(self) -> dict:
        """Where the curves came from, for the JSON beside ``curves``."""
        return {"along": self.along, "at": self.at, "period": self.period,
                "start": self.start, "branch_stopped": self.branch_stopped,
                "branch_message": self.branch_message, "events": self.events,
                "failed": self.failed}


def check_curves(model: MapModel, x: Axis, y: Axis, along: str = "y",
                 at: float | None = None, types=CURVE_TYPES, *, returns: int = 1,
                 start: float | None = None) -> float:
    """Everything about ``--curves`` that can be checked before work; returns the fixed
    value of the other axis (default its middle)."""
    if not (isinstance(returns, (int, np.integer)) and 1 <= returns <= MAX_RETURNS):
        raise ParameterError(f"--curves-period {returns}: the orbits' period k must be a "
                             f"whole number from 1 to {MAX_RETURNS}")
    if not model.coupled:
        raise ParameterError("--curves follows the coupled model's orbits: it needs a coupled "
                             "model (--case, --tract or a coupled preset), not the glottis "
                             "alone")
    if along not in ("x", "y"):
        raise ParameterError(f"--curves-along {along!r}: choose x or y (the axis the "
                             "one-parameter branch runs along)")
    unknown = set(types) - set(CURVE_TYPES)
    if unknown or not types:
        raise ParameterError(f"curve types {sorted(unknown) or '(none)'}: choose from "
                             f"{', '.join(CURVE_TYPES)}")
    a, o = (x, y) if along == "x" else (y, x)
    if a.start == a.stop:
        raise ParameterError(f"--curves: the branch runs along {a.name}, whose axis has one "
                             "value: give it a range (START != STOP)")
    if o.start == o.stop and at is None:
        at = o.start
    at = 0.5 * (o.start + o.stop) if at is None else float(at)
    lo, hi = sorted((o.start, o.stop))
    if not (math.isfinite(at) and lo <= at <= hi):
        raise ParameterError(f"--curves-at {at:g} {o.unit}: the fixed {o.name} must lie on its "
                             f"axis, in [{lo:g}, {hi:g}] {o.unit}")
    if start is not None:
        lo, hi = sorted((a.start, a.stop))
        if not (math.isfinite(start) and lo < start < hi):
            raise ParameterError(f"--curves-start {start:g} {a.unit}: the branch's start must "
                                 f"lie inside its axis ({a.name}), in ({lo:g}, {hi:g}) {a.unit}")
    return at


def bounding_curves(model: MapModel, x: Axis, y: Axis, *, along: str = "y",
                    at: float | None = None, types=CURVE_TYPES, dt: float = 2e-5,
                    ds: float = 0.02, ds_max: float = 0.05, max_steps: int = 150,
                    branch_steps: int = 200, stop_after: str | None = None,
                    marks=(), on_point=None, earlier=(), returns: int = 1,
                    start: float | None = None, switching: str = "ramp") -> MapCurves:
    """The bounding curves of the map of ``model`` over ``x`` × ``y`` (module text).

    along : "x" or "y", the axis the one-parameter branch runs along, from its START to its
        STOP (so an axis written from long to short tubes follows the branch that way); at :
        the other axis' value there (SI; default its middle); types : the curve types
        (:data:`~casvoice.continuation.bifurcation_curves.CURVE_TYPES`)
    ds, ds_max : the curves' arclength steps (fractions of the map); max_steps : the most
        steps of each curve in each direction (150: where Newton stagnates near 1e-5 in the
        scaled variables the steps shrink to a few 1e-3 of the map for a while, as set 2's
        grazing curve from a branch started at 0.19 m does near 1752 and 1852 Pa, and a
        crossing takes over 60 steps); branch_steps : of the branch; stop_after :
        end the branch at its first event of this type (e.g. "fold": where a locked branch
        ends; what lies beyond, on its unstable part, is then not continued)
    marks : more (name, value) pairs at which each curve's point is located (its crossing of
        the branch's line, ``at``, always is)
    on_point : ``on_point(curve_type, x, y)`` for every point of the branch (type "branch")
        and of the curves as found (e.g. progress)
    earlier : curves of other branches (other values of ``at``): an event that lies on one
        of them is not continued again (their ``marks`` must include this ``at``: pass
        every branch's value in ``marks``)
    returns : k, to follow a period-k orbit (a fixed point of P^k) and continue its curves
        (e.g. 2 for set 1's period-2 region); start : where along the axis the branch
        starts (inside it; default the axis' START): the orbit the simulation there settles
        on is followed both ways, to the axis' START and to its STOP, the events of both
        continued (a period-k orbit lives inside a region of the map, not at its edge)
    switching : the orbit maps' step with a switch of the glottis
        (:data:`~casvoice.continuation.coupled_orbits.SWITCHINGS`)
    """
    at = check_curves(model, x, y, along, at, types, returns=returns, start=start)
    model.check_axes(x, y)
    a, o = (x, y) if along == "x" else (y, x)

    def make1(mu):
        return model.build({a.name: mu, o.name: at})

    def make2(vx, vy):
        return model.build({x.name: vx, y.name: vy})

    def plane(mu):  # (x, y) of a branch point
        return (mu, at) if along == "x" else (at, mu)

    levels = {}

    def record(pt, fam):  # the section each branch point lies on (a branch may re-level)
        levels[id(pt)] = (fam.level, fam.rearm)
        if on_point is not None:
            on_point("branch", *plane(pt.mu))
        return stop_after is None or pt.label != stop_after

    out = MapCurves(a.name, at, period=returns, start=a.start if start is None else start)
    ends = [a.start, a.stop] if start is not None else [a.stop]
    events = []
    for end in ends:
        try:
            branch, _ = continue_coupled_orbits(make1, out.start, end, dt=dt,
                                                max_steps=branch_steps, on_point=record,
                                                returns=returns, switching=switching)
        except CasvoiceError as exc:
            out.branch_stopped, out.branch_message = "error", f"the branch did not start: {exc}"
            return out
        message = branch.message
        if stop_after is not None and branch.stopped == "callback":
            message = f"stopped at its first {stop_after} (stop_after)"
        if len(ends) > 1:
            message = f"towards {end:g} {a.unit}: {message}"
        out.branch_stopped = "; ".join(filter(None, (out.branch_stopped, branch.stopped)))
        out.branch_message = "; ".join(filter(None, (out.branch_message, message)))
        events += branch.events
    spans = [abs(ax.stop - ax.start) or (abs(ax.start) or 1.0) for ax in (x, y)]
    ranges = [tuple(sorted((ax.start, ax.stop))) for ax in (x, y)]
    # where each curve is located: the branch's own line first, then the caller's other
    # values, each once (a mark twice is two events of one name, which the engine refuses)
    curve_marks = list(dict.fromkeys([(o.name, float(at)),
                                      *((str(n), float(v)) for n, v in marks)]))
    for e in events:
        ex, ey = plane(e.mu)
        entry = {"type": e.kind, "value": float(e.mu), "used": False}
        out.events.append(entry)
        if e.kind not in types:
            continue
        if _on_earlier_curve([*earlier, *out.curves], e.kind, a.name, e.mu, o.name, at,
                             returns):
            continue
        level, rearm = levels.get(id(e.point), (None, None))
        if level is None:  # not reported by on_point: cannot tell its section
            out.failed.append({"type": e.kind, "start": [ex, ey],
                               "message": "the event's section is unknown"})
            continue
        entry["used"] = True

        def progress(kind, vx, vy, s):
            return None if on_point is None else on_point(kind, vx, vy)

        curve, failure = None, None
        for tol in (None, STAGNANT_TOL):
            try:
                curve = coupled_curve(e.kind, make2, level, rearm, e.point.x, ex, ey,
                                      names=(x.name, y.name), a_range=ranges[0],
                                      b_range=ranges[1], ab_scale=spans, dt=dt, ds=ds,
                                      ds_max=ds_max, max_steps=max_steps,
                                      marks=curve_marks, on_point=progress,
                                      returns=returns, switching=switching,
                                      **({} if tol is None else {"tol": tol}))
            except (CurveError, CasvoiceError, np.linalg.LinAlgError) as exc:
                failure = exc
                # Newton stagnates near 1e-5 (scaled) at some grazing starts (set 1's period-2
                # grazing at 800 Pa, 0.3865 m: last step 1.07e-05 after 10 iterations): once
                # more, to STAGNANT_TOL, still far inside the 1e-4 the curves are checked to
                if tol is None and "did not converge" in str(exc):
                    continue
                break
            if tol is not None:
                entry["tol"] = tol
            break
        if curve is None:
            out.failed.append({"type": e.kind, "start": [ex, ey], "message": str(failure)})
            continue
        out.curves.append(curve)
    return out


def _on_earlier_curve(curves: list[Curve], kind: str, along: str, mu: float, other: str,
                      at: float, period: int = 1) -> bool:
    """Whether an event of ``kind`` (of period-``period`` orbits) at ``along`` = mu
    (``other`` = at) is where an earlier curve of that kind crosses the branch's line again."""
    for c in curves:
        if c.type != kind or c.period != period:
            continue
        k = c.names.index(along)
        tol = SAME_EVENT * max(abs(mu), 1e-300)
        for p in c.at(other, at):  # its crossings of the line, the start's own left out
            if abs(p[k] - mu) <= tol and abs(p[k] - c.start[k]) > tol:
                return True
    return False
