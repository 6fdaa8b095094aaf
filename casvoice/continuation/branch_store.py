"""A continued branch on disk: the file of ``casvoice continue --out``, a store that a
killed or stopped continuation resumes from.

The file is a :class:`~casvoice.stores.JsonLinesStore` (locked while written, repaired in
place after a kill, another file refused untouched; see there) with format
``casvoice-branch/1``. Its header's ``meta`` names the problem: the model (preset or tube
set and its shape), the parameter, the start value and direction, the fixed assignments,
the section level if given and the step settings. Not in it: the end value (``--to``) and
``--max-steps``, so a rerun with another end extends or shortens the branch, and
``--doubled``.

Records, one per line (``"record"``):

* ``"point"``: a point of branch ``"branch"`` (``"period-1"``, or ``"period-2 from MU"``)
  with the printed fields (``value``, ``f0_hz``, ``stable``, ..., ``label``), the state
  ``x`` of the orbit's point on the section, ``converged`` on a located event, and, on the
  points a continuation steps from, ``restart``: the
  :class:`~casvoice.continuation.arclength.Restart` (state, tangent, next step size,
  arclength, steps, scales) and the section it lay on (``level``, ``rearm``, m;
  ``relevels``, ``steps_before``). Located event points inside a step have ``restart:
  null``.
* ``"stop"``: how a run of branch ``"branch"`` ended (``stopped``, ``message``), appended
  when it ends.

:meth:`BranchStore.plan` reads back what a rerun with an end value needs: the points kept,
the point to go on from, or that the branch is complete for that end (it reached or passed
it, or stopped for a reason a rerun would meet again).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import DataFileError
from ..stores import JsonLinesStore

FORMAT = "casvoice-branch/1"
#: Stops a rerun with the same settings would meet again at the same point: not retried.
FINAL_STOPS = ("ds_min", "error", "event", "loop", "hopf")
#: Keys of a point record that are the store's, not the printed point's.
STORE_KEYS = ("record", "branch_index", "x", "restart", "converged")


@dataclass
class Plan:
    """What a run of one branch does with the store: ``rows``, its points kept (in order,
    up to the end asked for); ``restart``, the restart record (a dict) of the last point to
    go on from, or None to start afresh; ``done``, why nothing is to be computed (None:
    compute), with ``stopped`` and ``message`` for the result then; ``pending``, stored
    points after the restart point (event points a kill cut off before the step's end
    point): the rerun finds them again and they are not written twice."""

    rows: list[dict] = field(default_factory=list)
    restart: dict | None = None
    done: str | None = None
    stopped: str = ""
    message: str = ""
    pending: list[dict] = field(default_factory=list)


class BranchStore(JsonLinesStore):
    """The branch file of one continuation problem (module text)."""

    FORMAT = FORMAT
    KIND = "branch"

    def __init__(self, path, meta: dict, *, replace: bool = False):
        self.records: list[dict] = []
        self._pending: dict[str, list[dict]] = {}
        super().__init__(path, meta, replace=replace)

    def _load(self, line_no: int, rec) -> None:
        if not (isinstance(rec, dict) and rec.get("record") in ("point", "stop")
                and isinstance(rec.get("branch"), str)):
            raise DataFileError(f"{self.path}: line {line_no} is not a branch record "
                                "(needs record: point or stop, and branch)")
        if rec["record"] == "point" and not isinstance(rec.get("value"), (int, float)):
            raise DataFileError(f"{self.path}: line {line_no} is a point without a value")
        self.records.append(rec)

    def points(self, branch: str) -> list[dict]:
        return [r for r in self.records if r["record"] == "point" and r["branch"] == branch]

    def branches(self) -> list[str]:
        """The names of the branches with points in the file, in the order they appear."""
        return list(dict.fromkeys(r["branch"] for r in self.records if r["record"] == "point"))

    def plan(self, branch: str, start: float, end: float) -> Plan:
        """What a run of ``branch`` from ``start`` towards ``end`` needs (see :class:`Plan`)."""
        direction = 1.0 if end > start else -1.0
        tol = 1e-12 * max(abs(end), abs(start), 1.0)
        rows, beyond = [], False
        for r in self.points(branch):
            if direction * (r["value"] - end) > tol:  # past the end: the branch is cut there
                beyond = True
                break
            rows.append(r)
        plan = Plan(rows=rows)
        if not rows:
            return plan
        if beyond or any(abs(r["value"] - end) <= tol for r in rows):
            plan.done, plan.stopped = "range", "range"
            plan.message = f"mu reached {end:.10g}, an end of mu_range (stored)"
            if beyond:
                plan.message = (f"the stored branch goes on past {end:.10g}: its points up to "
                                "there")
            return plan
        last = max((i for i, r in enumerate(rows) if r.get("restart")), default=None)
        if last is None:  # a file cut before its first full point: start afresh
            plan.rows = []
            return plan
        plan.restart = rows[last]["restart"]
        plan.pending = rows[last + 1:]
        plan.rows = rows[: last + 1]
        stops = [r for r in self.records if r["record"] == "stop" and r["branch"] == branch]
        if stops and stops[-1].get("stopped") in FINAL_STOPS and stops[-1].get(
                "at_value") == rows[last]["value"]:
            plan.done, plan.stopped = "stored", stops[-1]["stopped"]
            plan.message = stops[-1].get("message", "") + " (stored)"
            plan.rows, plan.pending = rows, []
        return plan

    def plan_free(self, branch: str, start: float, end: float) -> Plan:
        """As :meth:`plan` for a branch that may run either way within [start, end] (a
        doubled branch from its period doubling): its points in that range; complete when
        its last run ended (a stop recorded at its last restart point), else resumed."""
        lo, hi = min(start, end), max(start, end)
        rows = [r for r in self.points(branch) if lo <= r["value"] <= hi]
        plan = Plan(rows=rows)
        last = max((i for i, r in enumerate(rows) if r.get("restart")), default=None)
        if last is None:
            plan.rows = []
            return plan
        stops = [r for r in self.records if r["record"] == "stop" and r["branch"] == branch]
        if stops and stops[-1].get("at_value") == rows[last]["value"]:
            plan.done, plan.stopped = "stored", stops[-1]["stopped"]
            plan.message = stops[-1].get("message", "") + " (stored)"
            return plan
        plan.restart, plan.pending, plan.rows = rows[last]["restart"], rows[last + 1:], rows[: last + 1]
        return plan

    def expect(self, branch: str, pending: list[dict]) -> None:
        """Points the next run of ``branch`` will find again before any new one (a
        :attr:`Plan.pending`): :meth:`add_point` skips writing them."""
        self._pending[branch] = list(pending)

    def add_point(self, branch: str, row: dict) -> None:
        """Append the point ``row`` (a dict of JSON values) of ``branch``, unless it is the
        next of the points expected again (same label and value to 1e-9)."""
        pend = self._pending.get(branch)
        if pend:
            p = pend[0]
            if p.get("label") == row.get("label") and math.isclose(
                    p["value"], row["value"], rel_tol=1e-9, abs_tol=1e-300):
                pend.pop(0)
                return
            pend.clear()  # the rerun went elsewhere: keep what it finds
        rec = {"record": "point", "branch": branch, **row}
        self._write_line(rec)
        self.records.append(rec)

    def add_stop(self, branch: str, stopped: str, message: str, at_value: float | None) -> None:
        """Record how a run of ``branch`` ended, at the value of its last point."""
        rec = {"record": "stop", "branch": branch, "stopped": stopped, "message": message,
               "at_value": at_value}
        self._write_line(rec)
        self.records.append(rec)


def printed(row: dict) -> dict:
    """The point ``row`` without the store's own keys (what ``--json`` prints)."""
    return {k: v for k, v in row.items() if k not in STORE_KEYS}
