"""The sweep runner: failures recorded, resume after interruption, the store's checks, its
in-place repair and lock, and workers that exit when the sweep's process is killed."""

import builtins
import functools
import json
import os
import pathlib
import subprocess
import sys
import textwrap
import time

import pytest
from _sweep_tasks import (
    accumulate,
    blas_threads,
    crash_at,
    interrupt_at,
    not_a_dict,
    square,
    store_is_locked,
)

from casvoice import stores, sweeps
from casvoice.errors import DataFileError, ParameterError, StoreLockedError, WorkerError
from casvoice.sweeps import SweepStore, point_key, run_sweep
from casvoice.threads import USER_THREAD_VARIABLES

TESTS = pathlib.Path(__file__).resolve().parent
on_linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
needs_flock = pytest.mark.skipif(stores.fcntl is None, reason="no fcntl: stores are not locked")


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
        run_sweep(interrupt_at, pts(1, 2, 3, 4), store, workers=1, meta={"task": "squares"})
    kept = SweepStore(store, {"task": "squares"}).records
    assert set(kept) == {point_key({"x": 1}), point_key({"x": 2})}
    res = run_sweep(
        functools.partial(interrupt_at, stop=None),
        pts(1, 2, 3, 4),
        store,
        workers=1,
        meta={"task": "squares"},
    )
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


@pytest.fixture(params=["fork", "spawn"] if sys.platform.startswith("linux") else ["spawn"])
def start_method(request, monkeypatch):
    """The local pool's workers forked (Linux's way) and spawned (everywhere else's)."""
    monkeypatch.setattr(sweeps, "START_METHOD", request.param)
    return request.param


def test_process_pool_gives_the_serial_results(tmp_path, start_method):
    res = run_sweep(square, pts(1, 2, -3, 4), tmp_path / "p.jsonl", workers=2)
    assert res.column("y")[:2] == [1, 4] and res.points[2].error["type"] == "ParameterError"
    assert any(p.result["pid"] != os.getpid() for p in res.points if p.ok)


def test_this_process_computes_points_beside_its_workers(tmp_path, start_method):
    """workers=2 is this process and one worker: the worker gets the first point
    (and a second queued), this process the next, and the results are the serial ones."""
    xs = [1, 2, 3, 4, 5, 6]
    res = run_sweep(square, pts(*xs), tmp_path / "p.jsonl", workers=2)
    assert res.column("y") == [x * x for x in xs]
    pids = [p.result["pid"] for p in res.points]
    assert pids[0] != os.getpid() and pids[2] == os.getpid()
    assert len(set(pids)) == 2


@pytest.mark.skipif(any(os.environ.get(k) for k in USER_THREAD_VARIABLES),
                    reason="the user's thread variables are set: the sweep leaves them be")
def test_every_process_of_a_sweep_computes_on_one_blas_thread(tmp_path, start_method):
    """This process computes points beside its worker on one BLAS thread (a second one only
    contends with the worker for the cores), and has its own count back afterwards; so it
    does without workers (where another process holds the second core)."""
    from threadpoolctl import threadpool_info

    before = [i["num_threads"] for i in threadpool_info()]
    res = run_sweep(blas_threads, pts(1, 2, 3, 4), workers=2)
    assert {p.result["pid"] == os.getpid() for p in res.points} == {True, False}
    assert all(p.result["threads"] == 1 for p in res.points)
    assert [i["num_threads"] for i in threadpool_info()] == before
    # and a sweep without workers, whose process computes every point
    res = run_sweep(blas_threads, pts(5, 6), workers=1)
    assert all(p.result["threads"] == 1 and p.result["pid"] == os.getpid() for p in res.points)
    assert [i["num_threads"] for i in threadpool_info()] == before


def test_a_dying_worker_is_reported_and_finished_points_kept(tmp_path, start_method):
    store = tmp_path / "c.jsonl"
    # 3 workers: both points in the two workers (this process computes only what is left
    # once each worker has one, and its own crash would end the test run)
    with pytest.raises(WorkerError, match="run the same sweep again"):
        run_sweep(crash_at, pts(1, 2), store, workers=3, meta={"task": "crash"})
    res = run_sweep(
        functools.partial(crash_at, stop=None), pts(1, 2), store, workers=1, meta={"task": "crash"}
    )
    assert res.column("y") == [1, 4]


def test_a_dask_executor_runs_the_sweep(tmp_path):
    """Any concurrent.futures executor serves; dask's (extra [dask]) is checked when
    installed."""
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        res = run_sweep(square, pts(1, 2, -1), tmp_path / "d.jsonl", executor=client.get_executor())
        # a seeded sweep submits as its seeds finish: two lines from one root
        lines = run_sweep(functools.partial(accumulate, fail_at=3), pts(1, 2, 3, 4, 10, 20),
                          None, seeds=[None, 0, 1, 2, 0, 4], executor=client.get_executor())
    assert res.column("y")[:2] == [1, 4] and res.points[2].error["type"] == "ParameterError"
    assert [p.result["sum"] if p.ok else None for p in lines.points] == [1, 3, None, 7, 11, 31]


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
    assert json.loads(store.read_text().splitlines()[0])["meta"] == {
        "task": "_sweep_tasks.interrupt_at"
    }


# -- repair of a cut store: in place, never a rewrite ---------------------------------------


def _refuse_rewrites(monkeypatch):
    """Make every way of opening a file from scratch (mode "w"/"x", O_TRUNC, Path.write_*)
    fail, so a repair that rewrites the store cannot pass."""
    real_open, real_os_open = builtins.open, os.open

    def guarded_open(file, mode="r", *args, **kwargs):
        if "w" in mode or "x" in mode:
            raise AssertionError(f"{file} opened with mode {mode!r}")
        return real_open(file, mode, *args, **kwargs)

    def guarded_os_open(path, flags, *args, **kwargs):
        if flags & os.O_TRUNC:
            raise AssertionError(f"{path} opened with O_TRUNC")
        return real_os_open(path, flags, *args, **kwargs)

    def refused(self, *args, **kwargs):
        raise AssertionError(f"{self} rewritten")

    monkeypatch.setattr(builtins, "open", guarded_open)
    monkeypatch.setattr(os, "open", guarded_os_open)
    monkeypatch.setattr(pathlib.Path, "write_bytes", refused)
    monkeypatch.setattr(pathlib.Path, "write_text", refused)
    real_path_open = pathlib.Path.open
    monkeypatch.setattr(
        pathlib.Path,
        "open",
        lambda self, mode="r", *a, **k: (
            guarded_open(self, mode)
            if "w" in mode or "x" in mode
            else real_path_open(self, mode, *a, **k)
        ),
    )


def test_a_cut_store_is_repaired_in_place_keeping_every_complete_record(tmp_path, monkeypatch):
    store = tmp_path / "s.jsonl"
    run_sweep(square, pts(1, 2, -1), store, workers=1)
    whole = store.read_bytes()
    with open(store, "ab") as f:
        f.write(b'{"key": "{\\"x\\": 3}", "point": {"x": 3}, "sta')  # killed mid-write
    inode = store.stat().st_ino
    _refuse_rewrites(monkeypatch)
    with pytest.warns(RuntimeWarning, match="cut-off last line 5"):
        with SweepStore(store, {"task": "_sweep_tasks.square"}) as st:
            assert set(st.records) == {point_key({"x": x}) for x in (1, 2, -1)}
    assert store.read_bytes() == whole  # only the cut tail is gone
    assert store.stat().st_ino == inode  # the same file, cut in place
    res = run_sweep(square, pts(1, 2, -1, 3), store, workers=1)  # still no rewrite
    assert res.computed == 1 and res.column("y")[3] == 9


def test_a_last_record_that_lost_only_its_newline_is_kept(tmp_path):
    store = tmp_path / "s.jsonl"
    run_sweep(square, pts(1, 2), store, workers=1)
    store.write_bytes(store.read_bytes()[:-1])  # cut just before the final newline
    res = run_sweep(square, pts(1, 2, 3), store, workers=1)
    assert res.computed == 1 and res.column("y") == [1, 4, 9]
    assert len([json.loads(line) for line in store.read_text().splitlines()]) == 4


def test_a_one_line_file_that_is_not_a_sweep_is_refused_not_emptied(tmp_path):
    other = tmp_path / "notes.txt"
    other.write_text("x, y")  # one line, no newline: looks cut, but is no sweep header
    with pytest.raises(DataFileError, match="line 1"):
        run_sweep(square, pts(1), other, workers=1)
    assert other.read_text() == "x, y"


# -- the store's lock: one sweep per file ---------------------------------------------------

HOLD_LOCK = """
import fcntl, sys
f = open(sys.argv[1], "rb")
fcntl.flock(f, fcntl.LOCK_EX)
print("locked", flush=True)
sys.stdin.read()  # hold it until the test closes our stdin
"""


@needs_flock
def test_a_store_locked_by_another_process_is_refused_at_once(tmp_path):
    store = tmp_path / "s.jsonl"
    run_sweep(square, pts(1, 2), store, workers=1)
    before = store.read_bytes()
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD_LOCK, str(store)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline() == "locked\n"
        t0 = time.monotonic()
        with pytest.raises(StoreLockedError, match="another sweep") as info:
            run_sweep(square, pts(1, 2, 3, 4), store, workers=2)
        assert time.monotonic() - t0 < 1.0  # refused, not waiting
        assert str(store) in str(info.value) and "another file" in str(info.value)
        if os.path.exists("/proc/locks"):
            assert info.value.pid == holder.pid and f"pid {holder.pid}" in str(info.value)
        assert store.read_bytes() == before  # nothing written
    finally:
        holder.stdin.close()
        holder.wait(10)
    res = run_sweep(square, pts(1, 2, 3, 4), store, workers=1)
    assert res.computed == 2


@needs_flock
def test_the_lock_is_held_while_the_sweep_runs_and_released_however_it_ends(tmp_path, start_method):
    store = tmp_path / "s.jsonl"
    res = run_sweep(
        store_is_locked,
        [{"x": 1, "path": str(store)}, {"x": 2, "path": str(store)}],
        store,
        workers=3,  # both points in the two workers
    )
    assert res.column("locked") == [True, True]  # seen from the worker processes
    with SweepStore(store, {"task": "_sweep_tasks.store_is_locked"}):  # this process too
        with pytest.raises(StoreLockedError):
            run_sweep(store_is_locked, [{"x": 3, "path": str(store)}], store, workers=1)
    cut, crashed = tmp_path / "i.jsonl", tmp_path / "c.jsonl"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(interrupt_at, pts(1, 2, 3), cut, workers=1, meta={"task": "i"})
    with pytest.raises(WorkerError):
        run_sweep(crash_at, pts(1, 2), crashed, workers=3, meta={"task": "c"})
    assert not store_is_locked(0, cut)["locked"] and not store_is_locked(0, crashed)["locked"]
    done = run_sweep(
        functools.partial(crash_at, stop=None), pts(1, 2), crashed, workers=1, meta={"task": "c"}
    )  # the next sweep on the file takes the lock
    assert done.column("y") == [1, 4]


# -- orphaned workers: they exit when the sweep's process dies ------------------------------


def _stat(pid):
    """(state, ppid) of a process from /proc, or None once it is gone."""
    try:
        text = pathlib.Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    state, ppid = text[text.rindex(")") + 2 :].split()[:2]
    return state, int(ppid)


def _alive(pid):
    st = _stat(pid)
    return st is not None and st[0] not in "ZX"  # a zombie has exited, only not reaped


def _children(ppid):
    return {
        int(p.name)
        for p in pathlib.Path("/proc").iterdir()
        if p.name.isdigit() and (st := _stat(p.name)) is not None and st[1] == ppid
    }


def _wait_gone(pids, timeout):
    deadline = time.monotonic() + timeout
    while (alive := {p for p in pids if _alive(p)}) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive


def _reap(pids):
    """Kill what a failed test left behind (by pid: processes this test started)."""
    for pid in pids:
        if _alive(pid):
            os.kill(pid, 9)


@on_linux
@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_workers_and_the_resource_tracker_exit_when_the_sweep_process_is_killed(tmp_path,
                                                                               method):
    """Forked workers (Linux's default) and spawned ones (elsewhere) alike; a spawned pool
    has multiprocessing's resource tracker beside it, a forked one none (its semaphores
    are unlinked at once)."""
    pid_dir = tmp_path / "pids"
    pid_dir.mkdir()
    script = tmp_path / "parent.py"
    script.write_text(
        textwrap.dedent(f"""
            from _sweep_tasks import note_pid_and_sleep
            import casvoice.sweeps
            from casvoice.sweeps import run_sweep

            casvoice.sweeps.START_METHOD = {method!r}

            if __name__ == "__main__":
                run_sweep(note_pid_and_sleep,
                          [{{"x": i, "pid_dir": {str(pid_dir)!r}}} for i in range(2)],
                          workers=3)  # this process and the two spawned workers
        """)
    )
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])
    )
    parent = subprocess.Popen([sys.executable, str(script)], env=env)
    children = set()
    try:
        deadline = time.monotonic() + 60
        while len(list(pid_dir.iterdir())) < 2:  # both workers are running a 30 s point
            assert parent.poll() is None, "the sweep process ended early"
            assert time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.05)
        workers = {int(p.name) for p in pid_dir.iterdir()}
        children = _children(parent.pid)
        assert workers <= children
        tracker = {
            c
            for c in children
            if b"resource_tracker" in pathlib.Path(f"/proc/{c}/cmdline").read_bytes()
        }
        assert len(tracker) == (method == "spawn")
        parent.kill()  # SIGKILL: no cleanup in the parent at all
        parent.wait()
        left = _wait_gone(children, 5.0)
        assert not left, f"processes outlived the killed sweep: {sorted(left)}"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        _reap(children)


WATCHED = """
import os, pathlib, sys
from casvoice.sweeps import _watch_parent
pathlib.Path(sys.argv[1]).write_text(str(os.getpid()))
_watch_parent(os.getppid())
"""
MIDDLE = """
import subprocess, sys, time
subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2]])
time.sleep(60)
"""


@on_linux
def test_the_portable_watch_alone_ends_an_orphan(tmp_path):
    """The polling thread by itself (no PR_SET_PDEATHSIG) notices the parent's death."""
    note = tmp_path / "pid"
    middle = subprocess.Popen([sys.executable, "-c", MIDDLE, WATCHED, str(note)])
    watched = set()
    try:
        deadline = time.monotonic() + 30
        while not (note.exists() and note.read_text()):
            assert time.monotonic() < deadline, "the watched process did not start"
            time.sleep(0.05)
        watched = {int(note.read_text())}
        middle.kill()
        middle.wait()
        assert not _wait_gone(watched, 2.0)
    finally:
        if middle.poll() is None:
            middle.kill()
            middle.wait()
        _reap(watched)


def test_a_chained_sweep_hands_each_point_the_previous_result(tmp_path):
    """chain=True: in order, each task call gets the last successful result before it; a
    failed point is recorded and skipped over; an interrupted chain resumes from the last
    stored result."""
    store = tmp_path / "chain.jsonl"
    points = pts(1, 2, 3, 4)
    res = run_sweep(functools.partial(accumulate, fail_at=3), points, store, chain=True)
    assert [p.result["sum"] if p.ok else None for p in res.points] == [1, 3, None, 7]
    assert res.failed[0].error["type"] == "ValueError"
    # resume: only the points after the stored ones run, from the last stored result
    more = [*points, {"x": 10}]
    res2 = run_sweep(functools.partial(accumulate, fail_at=3), more, store, chain=True)
    assert res2.computed == 1 and res2.points[-1].result["sum"] == 17
    with pytest.raises(ParameterError, match="in order"):
        run_sweep(accumulate, points, None, chain=True, executor=object())


@pytest.mark.parametrize("workers", [1, 2])
def test_a_seeded_sweep_runs_its_lines_from_their_seeds(tmp_path, workers):
    """seeds: two lines from one root, 1 → 2 → 3 → 4 and 1 → 10 → 20, on the pool: each
    point's running sum follows its own line whatever order the workers finish in; below a
    failed point (3) the seed is the point above it (2); a resumed sweep recomputes only the
    missing points, from the stored seeds, and equals the unbroken one."""
    points = pts(1, 2, 3, 4, 10, 20)
    seeds = [None, 0, 1, 2, 0, 4]
    task = functools.partial(accumulate, fail_at=3)
    full = run_sweep(task, points, tmp_path / "full.jsonl", seeds=seeds, workers=workers)
    sums = [p.result["sum"] if p.ok else None for p in full.points]
    assert sums == [1, 3, None, 7, 11, 31]
    part = tmp_path / "part.jsonl"
    lines = (tmp_path / "full.jsonl").read_text().splitlines()
    kept = [ln for ln in lines[1:] if json.loads(ln)["point"]["x"] in (1, 10)]
    part.write_text("\n".join([lines[0], *kept]) + "\n")
    again = run_sweep(task, points, part, seeds=seeds, workers=workers)
    assert again.computed == 4
    assert [p.result["sum"] if p.ok else None for p in again.points] == sums
    with pytest.raises(ParameterError, match="before it"):
        run_sweep(task, pts(1, 2), None, seeds=[1, None])
    with pytest.raises(ParameterError, match="one"):
        run_sweep(task, pts(1, 2), None, seeds=[None, 0], chain=True)


# ---- the sweep command: its points checked when the arguments are read, failures by exit
# status (defect 12) -----------------------------------------------------------------------
def _sweep_cli(capsys, *argv):
    from casvoice.cli import main

    code = main(["sweep", *argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(
    "args,words",
    [
        (["--lengths", "nan"], ["--lengths", "finite", "m"]),
        (["--lengths", "inf"], ["--lengths", "finite", "m"]),
        (["--lengths", "-0.3"], ["--lengths", "-0.3 m", "(0.008, 3] m"]),
        (["--lengths", "0.005"], ["--lengths", "inlet"]),  # shorter than its own inlet
        (["--lengths", "5"], ["--lengths", "3] m"]),
        (["--lengths", "0.2,0.3,0.2"], ["0.2 m twice"]),
        (["--lengths", "0.2:nan:3"], ["STOP", "finite"]),
        (["--lengths", "0.2:0.3:0"], ["COUNT", "[1, 10000]"]),
        (["--duration", "nan"], ["--duration", "finite", "s"]),
        (["--duration", "0"], ["--duration", "(0, inf) s"]),
        (["--duration", "1e4"], ["need", "allowed", "--duration"]),  # the memory: its top
        (["--dt", "inf"], ["--dt", "finite", "s"]),
        (["--dt=-1e-5"], ["--dt", "(0, 0.6] s"]),
        (["--dt", "1"], ["--dt", "(0, 0.6] s"]),
        (["--dt", "1e-3"], ["too long for the accurate scheme"]),  # at the shortest tube
        (["--elements", "1"], ["--elements", "[2, 1000]"]),
        (["--elements", "5000"], ["--elements", "[2, 1000]"]),
        (["--mouth-area", "nan"], ["--mouth-area", "finite", "m^2"]),
        (["--mouth-area", "0"], ["--mouth-area", "m^2"]),
        (["--mouth-area", "1"], ["--mouth-area", "(0, 0.002] m^2"]),
        (["--inlet-length", "nan"], ["--inlet-length", "finite", "m"]),
        (["--inlet-length", "-0.01"], ["--inlet-length", "m"]),
        (["--inlet-length", "0.3"], ["--inlet-length", "shortest tube"]),
        (["--workers", "0"], ["--workers", "[1, 512]"]),
        (["--workers", "100000"], ["--workers", "[1, 512]"]),
        # --set: a parameter of the case's glottis, checked as the glottis checks it
        (["--set", "bogus=1"], ["unknown glottis parameter(s) ['bogus']", "known:", "p_sub"]),
        (["--set", "p_sub=high"], ["--set p_sub", "not a number"]),
        (["--set", "p_sub=-1"], ["p_sub = -1", "non-physical"]),
        (["--set", "p_sub=6000"], ["p_sub = 6000 Pa", "bound 5000 Pa", "physiological=0"]),
        (["--set", "A_m=1e-4"], ["A_m cannot be fixed", "--mouth-area"]),
    ],
)
def test_sweep_options_are_refused_when_read(capsys, tmp_path, monkeypatch, args, words):
    """Every numeric option, NaN/inf and both bounds, with its unit: exit 2 before any point
    runs, and nothing written (not even the store)."""
    monkeypatch.setenv("CASVOICE_MEMORY_BUDGET", "8e9")  # the same top on every machine
    store = tmp_path / "s.jsonl"
    argv = list(args) + ([] if "--lengths" in args else ["--lengths", "0.2,0.3"])
    argv += [] if "--workers" in args else ["--workers", "1"]
    code, out, err = _sweep_cli(capsys, *argv, "--out", str(store))
    assert code == 2, (out, err)
    for w in words:
        assert w in err, (w, err)
    assert not list(tmp_path.iterdir())


def test_failed_points_are_kept_and_reported_by_exit_status_3(capsys, tmp_path):
    """With the thesis scheme at 3e-5 s the 0.7 m tube breaks the step condition as it runs
    (the glottis closes too fast: it needs dt <= 1.3e-5 s) while the 0.2 m tube runs (it
    takes 4e-5 s): the good point is computed and kept, the failed one recorded, the exit
    status is 3 and stderr names the failed length; a rerun resumes (nothing computed) and
    still says 3."""
    store = tmp_path / "s.jsonl"
    argv = [
        "--scheme",
        "thesis",
        "--dt",
        "3e-5",
        "--lengths",
        "0.2,0.7",
        "--duration",
        "0.3",
        "--workers",
        "1",
        "--out",
        str(store),
        "--json",
    ]
    code, out, err = _sweep_cli(capsys, *argv)
    assert code == 3
    res = json.loads(out)
    assert [p["length"] for p in res["points"]] == [0.2] and res["computed"] == 2
    assert [(f["length"], f["type"]) for f in res["failed"]] == [(0.7, "StepSizeError")]
    assert "0.7 m" in err and "0.7 m" in res["notes"][0] and str(store) in res["notes"][0]
    records = [json.loads(line) for line in store.read_text().splitlines()[1:]]
    assert sorted((r["point"]["length"], r["status"]) for r in records) == [
        (0.2, "ok"),
        (0.7, "failed"),
    ]
    code, out, err = _sweep_cli(capsys, *argv[:-1])  # text mode: the failure printed too
    assert code == 3 and "0.700 failed: StepSizeError" in out and "note: 1 point(s)" in out
    assert "computed now" in out and " 0 computed now" in out


def test_the_points_that_run_at_once_must_fit_in_memory(monkeypatch):
    """A 0.6 s point needs ~20 MB and a worker process 200 MB: in a 300 MB budget two
    workers do not fit. Asked for, that is refused naming --workers 1; by default (one a
    CPU) the sweep takes the workers that fit and says so."""
    import numpy as np

    from casvoice.cli import build_parser
    from casvoice.cli.sweep import _check_runs

    def sweep_args(*argv):  # parsed, the case resolved as the command does (its default)
        args = build_parser().parse_args(["sweep", *argv])
        args.set_name, args.glottis = "set1", {}
        return args

    monkeypatch.setenv("CASVOICE_MEMORY_BUDGET", "300e6")
    lengths = np.array([0.2, 0.3, 0.4])
    with pytest.raises(ParameterError, match=r"2 point\(s\) at once .* use .*--workers 1"):
        _check_runs(sweep_args("--workers", "2"), lengths)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    workers, notes = _check_runs(sweep_args(), lengths)
    assert workers == 1 and "1 worker(s), not 2" in notes[0]
    workers, notes = _check_runs(sweep_args("--workers", "1"), lengths)
    assert workers == 1 and notes == []  # one point at a time in this process: fits


def test_the_progress_display_is_the_callers(tmp_path, capsys):
    """No display unless asked (the library draws none); a callable receives (done, total)
    in points, ending at the total; a bar on stderr with True; a bad value is refused before
    any point runs (no store written)."""
    run_sweep(square, pts(1, 2, 3), None, workers=1)
    assert capsys.readouterr().err == ""
    seen = []
    run_sweep(square, pts(1, 2, 3), None, workers=1, progress=lambda d, t: seen.append((d, t)))
    assert seen and seen[-1] == (3.0, 3.0) and all(t == 3.0 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    run_sweep(square, pts(1, 2), None, workers=1, progress=True)
    assert "100.0%" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="progress"):
        run_sweep(square, pts(1), tmp_path / "s.jsonl", workers=1, progress="yes")
    assert not (tmp_path / "s.jsonl").exists()
