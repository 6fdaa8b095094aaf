"""The sweep runner: failures recorded, resume after interruption, the store's checks."""

import functools
import json
import os

import pytest
from _sweep_tasks import crash_at, interrupt_at, not_a_dict, square

from casvoice.errors import DataFileError, ParameterError, WorkerError
from casvoice.sweeps import SweepStore, point_key, run_sweep


def pts(*xs):
    return [{"x": x} for x in xs]


def test_results_in_point_order_and_a_failed_point_is_recorded(tmp_path):
    store = tmp_path / "s.jsonl"
    res = run_sweep(square, pts(3, -1, 2), store, workers=1)
    assert [p.status for p in res.points] == ["ok", "failed", "ok"]
    assert res.column("y")[0] == 9 and res.column("y")[2] == 4
    err = res.points[1].error
    assert err["type"] == "ParameterError" and "non-negative" in err["message"]
    lines = store.read_text().splitlines()
    assert json.loads(lines[0])["meta"] == {"task": "_sweep_tasks.square"}
    assert len(lines) == 4  # header + one record a point


def test_resume_runs_only_what_is_missing(tmp_path):
    store = tmp_path / "s.jsonl"
    run_sweep(square, pts(1, 2, -1), store, workers=1)
    again = run_sweep(square, pts(1, 2, -1, 4), store, workers=1)
    assert again.computed == 1 and again.column("y")[3] == 16
    retried = run_sweep(square, pts(1, 2, -1, 4), store, workers=1, retry_failed=True)
    assert retried.computed == 1  # the failed point only


def test_interrupted_sweep_keeps_what_it_finished(tmp_path):
    store = tmp_path / "s.jsonl"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(interrupt_at, pts(1, 2, 3, 4), store, workers=1,
                  meta={"task": "squares"})
    kept = SweepStore(store, {"task": "squares"}).records
    assert set(kept) == {point_key({"x": 1}), point_key({"x": 2})}
    res = run_sweep(functools.partial(interrupt_at, stop=None), pts(1, 2, 3, 4), store,
                    workers=1, meta={"task": "squares"})
    assert res.computed == 2 and res.column("y") == [1, 4, 9, 16]


def test_a_cut_off_last_line_is_dropped_and_rerun(tmp_path):
    store = tmp_path / "s.jsonl"
    run_sweep(square, pts(1, 2), store, workers=1)
    with open(store, "a") as f:
        f.write('{"key": "{\\"x\\": 3}", "point": {"x": 3}, "sta')  # killed mid-write
    with pytest.warns(RuntimeWarning, match="cut-off last line"):
        res = run_sweep(square, pts(1, 2, 3), store, workers=1)
    assert res.computed == 1 and res.column("y") == [1, 4, 9]
    assert all(json.loads(line) for line in store.read_text().splitlines())


def test_store_refuses_another_sweep_and_damage(tmp_path):
    store = tmp_path / "s.jsonl"
    run_sweep(square, pts(1, 2), store, workers=1, meta={"a": 1})
    with pytest.raises(DataFileError, match="different sweep"):
        run_sweep(square, pts(1), store, workers=1, meta={"a": 2})
    lines = store.read_text().splitlines()
    store.write_text("\n".join([lines[0], "not json", lines[2]]) + "\n")
    with pytest.raises(DataFileError, match="line 2"):
        run_sweep(square, pts(1), store, workers=1, meta={"a": 1})
    other = tmp_path / "o.jsonl"
    other.write_text('{"hello": 1}\n')
    with pytest.raises(DataFileError, match="not a casvoice sweep file"):
        run_sweep(square, pts(1), other, workers=1)


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="workers"):
        run_sweep(square, pts(1, 2), workers=0)
    with pytest.raises(ParameterError, match="JSON"):
        run_sweep(square, [{"x": object()}], workers=1)
    res = run_sweep(not_a_dict, pts(1), workers=1)
    assert res.points[0].error["type"] == "TypeError"


def test_process_pool_gives_the_serial_results(tmp_path):
    res = run_sweep(square, pts(1, 2, -3, 4), tmp_path / "p.jsonl", workers=2)
    assert res.column("y")[:2] == [1, 4] and res.points[2].error["type"] == "ParameterError"
    assert all(p.result["pid"] != os.getpid() for p in res.points if p.ok)


def test_a_dying_worker_is_reported_and_finished_points_kept(tmp_path):
    store = tmp_path / "c.jsonl"
    with pytest.raises(WorkerError, match="run the same sweep again"):
        run_sweep(crash_at, pts(1, 2), store, workers=2, meta={"task": "crash"})
    res = run_sweep(functools.partial(crash_at, stop=None), pts(1, 2), store, workers=1,
                    meta={"task": "crash"})
    assert res.column("y") == [1, 4]


def test_a_dask_executor_runs_the_sweep(tmp_path):
    """Any concurrent.futures executor serves; dask's (extra [dask]) is checked when
    installed."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = run_sweep(square, pts(1, 2, -1), tmp_path / "d.jsonl",
                        executor=client.get_executor())
    assert res.column("y")[:2] == [1, 4] and res.points[2].error["type"] == "ParameterError"


def test_a_header_cut_short_is_written_again(tmp_path):
    store = tmp_path / "s.jsonl"
    store.write_text('{"format": "casvoice-sw')  # killed while writing the header
    with pytest.warns(RuntimeWarning, match="cut-off last line"):
        res = run_sweep(square, pts(2), store, workers=1)
    assert res.column("y") == [4]
    assert json.loads(store.read_text().splitlines()[0])["format"] == "casvoice-sweep/1"


def test_default_meta_names_the_function_of_a_partial(tmp_path):
    store = tmp_path / "s.jsonl"
    run_sweep(functools.partial(interrupt_at, stop=None), pts(1), store, workers=1)
    assert json.loads(store.read_text().splitlines()[0])["meta"] == {"task": "_sweep_tasks.interrupt_at"}
