"""The rows of a continued branch (casvoice.continuation.records), on made-up points whose
every field is known by hand: what ``casvoice continue`` prints and its branch file keeps."""

import json

import numpy as np
import pytest

from casvoice.continuation.arclength import Point
from casvoice.continuation.records import BranchRecords, branch_events, orbit_record


def point(mu, label=None, ds_next=0.01):
    lam = np.array([-1.0, 0.5j, -0.5j, 0.3, 0.2, 0.1, 0.05])  # by descending modulus
    return Point(x=np.array([1e-4, 2.0]), mu=mu, tangent=np.array([0.6, 0.8]),
                 multipliers=lam, stable=False, s=0.1, label=label, ds_next=ds_next, steps=3,
                 converged=None if label is None else True)


def test_a_glottis_row():
    row = orbit_record(point(300.0), [0.01], 2e-5, 2.5e-5, {"level": 1.5e-4})
    assert list(row) == ["value", "f0_hz", "stable", "closes", "min_dW1", "multipliers_abs",
                         "regime", "label", "converged", "x", "restart"]
    assert row["f0_hz"] == pytest.approx(100.0) and row["closes"]  # 20 µm <= eps = 25 µm
    assert row["regime"] == "periodic" and row["stable"] is False
    assert row["multipliers_abs"] == pytest.approx([1.0, 0.5, 0.5, 0.3, 0.2, 0.1])  # six
    assert row["restart"]["level"] == 1.5e-4 and row["restart"]["mu"] == 300.0
    assert row["restart"]["ds"] == 0.01 and row["restart"]["steps"] == 3
    json.dumps(row)  # JSON values only: the branch file holds it as it is
    opened = orbit_record(point(300.0), [0.01], 3e-5, 2.5e-5, {"level": 1.5e-4})
    assert not opened["closes"] and opened["regime"] == "periodic-no-closure"


def test_a_doubled_tube_row_and_the_events():
    """A point of P∘P: F0 = 2/(T1 + T2), regime period-2; the tube's fields after the value;
    an event point inside a step has no restart; the events repeat the fields asked for."""
    section = {"level": 2e-4, "rearm": 1e-4, "relevels": 1, "steps_before": 4}
    fields = {"length": 0.3, "F1": 290.0}
    row = orbit_record(point(0.3, "period-doubling", ds_next=None), [0.004, 0.006], 1e-3,
                       2.5e-5, section, fields=fields, branch="period-2 from 0.31")
    assert list(row)[:3] == ["value", "length", "F1"]
    assert row["f0_hz"] == pytest.approx(200.0) and row["regime"] == "period-2"
    assert row["periods_s"] == [0.004, 0.006] and row["branch"] == "period-2 from 0.31"
    assert row["restart"] is None and not row["closes"]
    plain = orbit_record(point(0.31), [0.005], 1e-3, 2.5e-5, section, fields=fields,
                         branch="period-1")
    assert plain["restart"]["relevels"] == 1 and plain["restart"]["rearm"] == 1e-4
    rows = [plain, row]
    (event,) = branch_events(rows, ("length", "branch"))
    assert event == {"type": "period-doubling", "value": 0.3, "converged": True,
                     "length": 0.3, "branch": "period-2 from 0.31"}
    run = BranchRecords(rows, "range", "", 2e-4, event_fields=("F1",))
    assert [r["value"] for r in run.branch_rows()] == [0.31]
    assert run.events()[0]["F1"] == 290.0
    assert all("x" not in p and "restart" not in p for p in run.points())
