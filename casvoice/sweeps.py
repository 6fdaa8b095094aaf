"""Parameter sweeps: many independent runs on a process pool, kept as they finish.

``run_sweep(task, points, store)`` calls ``task(**point)`` for every point, in worker
processes (a local ``ProcessPoolExecutor`` beside this process, which computes points too,
or any ``concurrent.futures.Executor`` you pass, such as
``dask.distributed.Client(...).get_executor()``). Each finished point is appended at
once to a JSON Lines file, so

* a point that fails (a :class:`~casvoice.errors.CasvoiceError` or any other exception) is
  recorded with its error class and message, and the sweep goes on;
* an interrupted sweep (Ctrl-C, a killed job) keeps every point it finished, and running the
  same sweep again with the same file computes only what is missing.

The file's first line names the sweep (``meta``: the task and its fixed settings); a rerun
with different settings is refused rather than mixed in. A sweep holds an exclusive lock on
its file while it runs, so a second sweep on the same file stops at once with
:class:`~casvoice.errors.StoreLockedError` instead of computing everything again (no lock
where ``fcntl`` is missing, i.e. on Windows: run one sweep per file there). The workers of
the local pool exit when the sweep's process dies (even by ``kill -9``) rather than finishing
their queue as orphans. A sweep compiles once: on Linux the local pool's workers are forked
with the functions this process prepared (:data:`START_METHOD`), elsewhere, and on a
caller's executor, they load them from the on-disk cache (:mod:`casvoice.engines.compile`).
"""

from __future__ import annotations

import atexit
import collections
import concurrent.futures as cf
import contextlib
import ctypes
import functools
import importlib
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from .engines.compile import RECIPES_ENV, recipes_for_children
from .errors import DataFileError, ParameterError, WorkerError
from .progress import check_progress, open_progress
from .stores import JsonLinesStore
from .threads import single_threaded, single_threaded_children

FORMAT = "casvoice-sweep/1"


@dataclass
class PointResult:
    """One point of a sweep: its inputs, ``status`` ("ok" or "failed"), the task's
    ``result`` (a dict) or the ``error`` (``{"type", "message"}``), and its wall time (s)."""

    point: dict
    status: str
    result: dict | None = None
    error: dict | None = None
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_json(self) -> dict:
        return {
            "key": point_key(self.point),
            "point": self.point,
            "status": self.status,
            "result": self.result,
            "error": self.error,
            "wall_s": self.wall_s,
        }


@dataclass
class SweepResult:
    """All points of a sweep in the order they were given; ``computed`` counts the points
    run now, the rest came from the store."""

    points: list[PointResult]
    computed: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def failed(self) -> list[PointResult]:
        return [p for p in self.points if not p.ok]

    def column(self, name: str) -> list:
        """``result[name]`` of every point (NaN where the point failed)."""
        return [p.result[name] if p.ok else math.nan for p in self.points]


def point_key(point: dict) -> str:
    """The identity of a point: its canonical JSON (sorted keys, exact float repr)."""
    return json.dumps(point, sort_keys=True, allow_nan=True)


class SweepStore(JsonLinesStore):
    """An append-only JSON Lines file of :class:`PointResult` records after a header line
    (see :class:`~casvoice.stores.JsonLinesStore`: locked while open, repaired in place,
    another sweep's file refused). ``records`` maps each point's key to its result."""

    FORMAT = FORMAT
    KIND = "sweep"

    def __init__(self, path, meta: dict):
        self.records: dict[str, PointResult] = {}
        super().__init__(path, meta)

    def _load(self, line_no: int, rec) -> None:
        try:
            self.records[rec["key"]] = PointResult(
                rec["point"],
                rec["status"],
                rec.get("result"),
                rec.get("error"),
                rec.get("wall_s", 0.0),
            )
        except (KeyError, TypeError):
            raise DataFileError(
                f"{self.path}: line {line_no} is not a sweep record (needs key, point, status)"
            ) from None

    def append(self, rec: PointResult) -> None:
        self._write_line(rec.to_json())
        self.records[point_key(rec.point)] = rec


def _run_point(task: Callable[..., dict], point: dict, recipes: str | None = None) -> PointResult:
    """Worker side: run one point, turning any exception into a failed record. ``recipes``:
    the compiled functions the sweep's process built (:data:`RECIPES_ENV`), for a worker
    started before they were."""
    if recipes and recipes != "{}":
        os.environ[RECIPES_ENV] = recipes
    t0 = time.perf_counter()
    try:
        result = task(**point)
        if not isinstance(result, dict):
            raise TypeError(f"a sweep task must return a dict, got {type(result).__name__}")
        json.dumps(result, allow_nan=True)  # fail here, not when writing the store
        return PointResult(point, "ok", result=result, wall_s=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a failed point is data, not a crash
        return PointResult(
            point,
            "failed",
            error={"type": type(exc).__name__, "message": str(exc)},
            wall_s=time.perf_counter() - t0,
        )


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_PARENT_POLL_S = 0.5


def _parent_gone(parent_pid: int) -> bool:
    if os.name == "posix":
        # an orphan is re-parented (to init or a subreaper), so its ppid changes
        return os.getppid() != parent_pid
    parent = multiprocessing.parent_process()  # Windows: a handle on the parent process
    return parent is not None and not parent.is_alive()


def _watch_parent(parent_pid: int) -> None:
    while not _parent_gone(parent_pid):
        time.sleep(_PARENT_POLL_S)
    os._exit(1)  # nobody is left to take the result; skip the pool's shutdown handshake


#: How the local pool starts its workers. On Linux they are forked once this process has
#: prepared (:func:`run_sweep`'s ``prepare``), so they start with its imports and compiled
#: functions instead of spending 0.45-0.7 s importing them (a 52-tube sweep with 2 workers:
#: 2.30-2.79 s forked against 2.62-2.97 s spawned, five alternating runs). The sweep holds
#: one BLAS thread while they fork (:mod:`casvoice.threads`), which they inherit. Elsewhere
#: fork is unsafe (macOS) or missing (Windows): they are spawned, and import first.
START_METHOD = "fork" if sys.platform.startswith("linux") else "spawn"


def _worker_init(parent_pid: int, store_fd: int | None = None) -> None:
    """Initializer of the local pool's workers: exit when the sweep's process dies; a
    forked worker closes its copy of the store's descriptor ``store_fd``, so that the
    store's lock (an ``flock``, shared by every copy of the descriptor) goes when the
    sweep's process closes it, whether or not a worker is still on its way out.

    A worker whose parent is killed (``kill -9``, the OOM killer, a cluster's job limit)
    would otherwise run the task it holds to the end and then wait forever on its queue.
    On Linux the kernel sends SIGTERM at the parent's death (``PR_SET_PDEATHSIG``), which
    also stops a task stuck in C code that never releases the GIL. Everywhere, a daemon
    thread polls for the parent every 0.5 s, which covers other platforms and the race of a
    parent dying before ``prctl`` ran. (The death signal fires when the parent *thread*
    that spawned the worker ends; that is the thread in :func:`run_sweep`, which outlives
    the pool except after an interruption, when the workers are not wanted anyway.) The
    multiprocessing resource tracker needs nothing: it exits when the last process holding
    its pipe (parent and workers) is gone.
    """
    if store_fd is not None:
        os.close(store_fd)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):  # no libc symbol: the thread still watches
            ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if _parent_gone(parent_pid):
        os._exit(1)
    threading.Thread(
        target=_watch_parent, args=(parent_pid,), name="casvoice-watch-parent", daemon=True
    ).start()
    atexit.register(_exit_now)


def _exit_now() -> None:
    """A spawned worker, leaving (a forked one leaves by ``os._exit`` already): flush its
    output and exit without the interpreter's teardown of CasADi's, SciPy's and NumPy's
    modules (0.08-0.13 s, which the end of every sweep waited for). Nothing is left to clean
    up by then: the worker's results are sent (multiprocessing runs its finalizers, which
    flush its queues, before the interpreter exits and runs this). atexit runs the last
    registered first, so what a task registers still runs; what was registered before the
    worker started is skipped (logging's final flush: its stream handlers flush every record
    anyway)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(0)


@contextlib.contextmanager
def _workers_environment():
    """Environment for the workers started inside: one thread per numerical library, unless
    the user set otherwise (:mod:`casvoice.threads`: two workers × two OpenBLAS threads on 2
    cores ran a straight-tube sweep 3× slower), and the compiled functions this process
    built (their libraries), so that a worker loads them instead of building them again."""
    saved = os.environ.get(RECIPES_ENV)
    os.environ[RECIPES_ENV] = recipes_for_children()
    try:
        with single_threaded_children():
            yield
    finally:
        if saved is None:
            os.environ.pop(RECIPES_ENV, None)
        else:
            os.environ[RECIPES_ENV] = saved


def read_sweep(path) -> tuple[dict, list[dict]]:
    """``(meta, results)`` of a sweep file, read only (no lock, no repair): its header's meta
    and the ``result`` of every successful point, in the order they were written (a carried
    sweep's chain order). A cut-off last line is skipped; anything else that is not a sweep
    record raises :class:`~casvoice.errors.DataFileError` naming the file and line."""
    path = Path(path)
    try:
        lines = path.read_bytes().split(b"\n")
    except OSError as exc:
        raise DataFileError(f"{path}: cannot read the sweep file ({exc.strerror})") from None
    meta, results = None, []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            if i == len(lines) - 1:  # an interrupted last write
                break
            raise DataFileError(f"{path}: line {i + 1} is not JSON") from None
        if meta is None:
            if not isinstance(rec, dict) or rec.get("format") != FORMAT:
                raise DataFileError(f'{path}: not a casvoice sweep file (no "format": "{FORMAT}")')
            meta = rec.get("meta", {})
        elif isinstance(rec, dict) and rec.get("status") == "ok" and isinstance(rec.get("result"), dict):
            results.append(rec["result"])
    if meta is None:
        raise DataFileError(f"{path}: empty, not a casvoice sweep file")
    return meta, results


def run_sweep(
    task: Callable[..., dict],
    points: Iterable[dict],
    store: str | os.PathLike | None = None,
    *,
    meta: dict | None = None,
    workers: int | None = None,
    executor: cf.Executor | None = None,
    retry_failed: bool = False,
    progress=None,
    label: str = "sweep",
    chain: bool = False,
    seeds: list[int | None] | None = None,
    prepare: Callable[[], object] | None = None,
) -> SweepResult:
    """Run ``task(**point)`` for every point; returns a :class:`SweepResult`.

    task : a module-level function (it is pickled to the workers) returning a dict of
        JSON-serialisable values
    points : dicts of JSON-serialisable values (numbers, strings); duplicates run once
    store : JSON Lines file; points already in it are not run again (failed ones only with
        ``retry_failed``). ``None`` keeps results in memory only.
    meta : what identifies the sweep besides its points (task settings); stored in the
        file's header and checked on resume. Defaults to the task's qualified name.
    workers : processes that compute points (default: CPU count): this one and
        ``workers - 1`` workers (:data:`START_METHOD`), so ``workers=1`` runs every point
        here. This process computes points between collecting the workers' results,
        because it has already imported the task (a spawned worker spends ~0.5 s on that
        first). A point that crashes this process (a segfault, not an exception) then ends
        the sweep; finished points are in the store either way. Every process of the
        sweep computes on one BLAS thread (:mod:`casvoice.threads`) unless the user set
        the threads' variables.
    executor : a ``concurrent.futures.Executor`` to use instead of a local pool (e.g. dask's
        ``client.get_executor()``); the caller owns its lifetime
    progress : the display, as for :func:`casvoice.simulate`: None (default) or False, none
        (the caller's to choose; the command line passes a
        :class:`~casvoice.progress.ProgressBar`, drawn on a terminal for sweeps over 2 s);
        True, a bar on stderr; a callable ``progress(done, total)`` (points)
    chain : run the points one after the other, in the order given, in this process, and
        call ``task(**point, previous=result)`` with the result of the last point that
        succeeded before it (None for the first): a sweep that carries its state from point
        to point. Resumed, it skips the stored points and hands the next one the last stored
        result, so a chain interrupted anywhere continues where it stopped.
    seeds : the points as a forest on the pool: ``seeds[i]`` the index of the point whose
        result seeds point ``i`` (None: a root). ``task(**point, previous=result)`` gets the
        result of its seed, or where that point failed, of the nearest one up its line that
        succeeded (None above a root). A point is submitted as soon as its seed is known,
        so independent lines (a map's rows) run in parallel, each point's seed fixed by the
        forest and not by the order they finish in: a resumed sweep equals an unbroken one.
        Every seed must come before the points it seeds, and points may not repeat.

    Ctrl-C stops the sweep: finished points are in the store, pending ones are cancelled,
    and ``KeyboardInterrupt`` propagates.

    prepare : work this process does before the points can run (e.g. building the compiled
        functions the task uses), called once after the store is opened. Forked workers
        start after it and inherit what it built; spawned ones (and as many of an
        ``executor``'s as this sweep would start locally) import the task's module while it
        runs, and are handed the functions it compiled, which they load instead of
        building them.

    Where the workers are spawned (:data:`START_METHOD`: not on Linux) a script that starts
    a sweep must do so under ``if __name__ == "__main__":``, or every worker runs the script
    again; keep the guard anywhere, so that the script runs on every platform.
    """
    points = [dict(p) for p in points]
    for p in points:
        try:
            point_key(p)
        except TypeError as exc:
            raise ParameterError(f"sweep point {p!r} is not JSON-serialisable: {exc}") from None
    check_progress(progress)
    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:  # checked before the store is opened: a refused call leaves no file
        raise ParameterError(f"workers = {workers} must be at least 1")
    if meta is None:
        fn = getattr(task, "func", task)  # functools.partial: name the function
        meta = {"task": f"{fn.__module__}.{fn.__qualname__}"}
    # The store (and its lock) is held for the whole sweep and released however it ends:
    # normally, on an error, or on Ctrl-C.
    if chain and executor is not None:
        raise ParameterError("a chained sweep runs its points in order in this process: "
                             "it takes no executor")
    if chain and seeds is not None:
        raise ParameterError("chain and seeds are two ways of seeding: give one")
    forest = None if seeds is None else _Forest(points, seeds)
    with SweepStore(store, meta) if store is not None else contextlib.nullcontext() as st:
        if chain:
            if prepare is not None:
                prepare()
            results, computed = _chain(task, points, st, retry_failed, progress, label)
        else:
            results, computed = _sweep(
                task, points, st, n_workers, executor, retry_failed, progress, label, prepare,
                forest,
            )
    return SweepResult([results[point_key(p)] for p in points], computed=computed, meta=meta)


class _Forest:
    """A seeded sweep's lines (:func:`run_sweep`'s ``seeds``): which point seeds which."""

    def __init__(self, points: list[dict], seeds: list[int | None]):
        keys = [point_key(p) for p in points]
        if len(seeds) != len(points):
            raise ParameterError(f"seeds has {len(seeds)} entries for {len(points)} points")
        if len(set(keys)) != len(keys):
            raise ParameterError("a seeded sweep's points must not repeat")
        self.parent: dict[str, str | None] = {}
        self.children: dict[str, list[str]] = {k: [] for k in keys}
        for i, (k, j) in enumerate(zip(keys, seeds)):
            if j is not None and not (isinstance(j, int) and 0 <= j < i):
                raise ParameterError(f"seeds[{i}] = {j!r}: a point's seed must be the index "
                                     "of a point before it")
            self.parent[k] = None if j is None else keys[j]
            if j is not None:
                self.children[keys[j]].append(k)

    _PENDING = object()

    def seed(self, key: str, results: dict):
        """The result that seeds ``key``: its seed's, or up the line past failed points;
        None above a root; ``_PENDING`` while a point on the way has not run."""
        a = self.parent[key]
        while a is not None:
            rec = results.get(a)
            if rec is None:
                return self._PENDING
            if rec.ok:
                return rec.result
            a = self.parent[a]
        return None


def _chain(task, points, st, retry_failed, progress, label):
    """The body of a chained :func:`run_sweep`: the points in order, each handed the result
    of the last one that succeeded before it."""
    known = st.records if st is not None else {}
    results, previous, computed = dict(known), None, 0
    todo = sum(1 for p in points if not (point_key(p) in known
                                         and (known[point_key(p)].ok or not retry_failed)))
    with open_progress(progress, todo, label) as bar:
        for p in points:
            k = point_key(p)
            rec = known.get(k)
            if rec is None or (not rec.ok and retry_failed):
                rec = _run_point(functools.partial(task, previous=previous), p)
                results[k] = rec
                if st is not None:
                    st.append(rec)
                computed += 1
                bar.update(computed, f"{computed}/{todo}")
            if rec.ok:
                previous = rec.result
    return results, computed


def _warm(module: str) -> None:
    """Worker side, at its start: import the task's module (casvoice, NumPy, SciPy, CasADi:
    a second or two) while the sweep's process prepares."""
    importlib.import_module(module)


def _sweep(task, points, st, n_workers, executor, retry_failed, progress, label,
           prepare=None, forest=None):
    """The body of :func:`run_sweep` with the store open: returns (results by key, number
    of points computed now). With a ``forest`` (seeded lines), a point is submitted once
    its seed's result is known."""
    known = st.records if st is not None else {}
    todo, seen = [], set()
    for p in points:
        k = point_key(p)
        if k in seen:
            continue
        seen.add(k)
        if k in known and (known[k].ok or not retry_failed):
            continue
        todo.append(p)
    results = dict(known)
    if forest is not None:  # a rerun's seeds come from this run's results, not the store's
        for p in todo:
            results.pop(point_key(p), None)

    def keep(rec: PointResult) -> None:
        results[point_key(rec.point)] = rec
        if st is not None:
            st.append(rec)

    def job(p):
        """The task of point ``p``, with its seed where the sweep is seeded; None while the
        seed has not run."""
        if forest is None:
            return task
        seed = forest.seed(point_key(p), results)
        return None if seed is forest._PENDING else functools.partial(task, previous=seed)

    with open_progress(progress, len(todo), label) as bar:
        if executor is None and (n_workers == 1 or len(todo) <= 1):
            # one BLAS thread here too: the points' matrices are small, and where another
            # process holds the second core a second thread only waits for it (a tube's
            # F1 eigenproblem: 0.7 ms on one thread, 30-40 ms on two beside a busy process)
            with single_threaded():
                if prepare is not None and todo:
                    prepare()
                for i, p in enumerate(todo):  # in order: every seed runs before its points
                    keep(_run_point(job(p), p))
                    bar.update(i + 1, f"{i + 1}/{len(todo)}")
            return results, len(todo)
        own = executor is None
        # A local pool: this process computes points too, beside n - 1 workers. It has the
        # task's module imported and (with ``prepare``) its functions built, where a spawned
        # worker first spends 0.45-0.7 s importing (with 2 spawned workers on 2 cores, their
        # two imports held both cores while this process waited: a sixth of a 52-tube
        # sweep's 3 s of points); forked ones (START_METHOD) inherit both.
        pool_size = min(n_workers - 1, len(todo)) if own else None
        forked = own and START_METHOD == "fork"
        ex = executor or cf.ProcessPoolExecutor(
            max_workers=pool_size,
            mp_context=multiprocessing.get_context(START_METHOD),
            # workers exit when this process dies, instead of living on as orphans; forked
            # ones let go of the store's descriptor, whose lock is this process's alone
            initializer=_worker_init,
            initargs=(os.getpid(), st.fileno() if forked and st is not None else None),
        )
        # one BLAS thread here while this process computes points beside its workers (set
        # first: it steps aside where the thread variables are set, as the next line does),
        # and the whole sweep in the workers' environment: a seeded one submits as it goes,
        # and the pool may start a worker at any submit
        own_blas = single_threaded() if own else contextlib.nullcontext()
        with own_blas, _workers_environment():
            if prepare is not None and forked:
                prepare()  # before the first submit forks the workers: they inherit it
            elif prepare is not None:
                try:
                    # start the workers now: they import while this prepares (a spawned
                    # pool's, started by these submits, and a cluster's, started bare)
                    module = getattr(getattr(task, "func", task), "__module__", None)
                    for _ in range(pool_size if own else min(n_workers, len(todo))):
                        ex.submit(_warm, module or "casvoice")
                    prepare()
                except BaseException:
                    if own:
                        ex.shutdown(wait=False, cancel_futures=True)
                    raise
            recipes = recipes_for_children()
            waiting = {point_key(p): p for p in todo}
            ready: collections.deque = collections.deque()  # (task, point), in turn
            running: dict = {}
            done = 0

            def release(keys) -> None:
                """Move the points of ``keys`` whose seed is known to ``ready``."""
                for k in keys:
                    p = waiting.get(k)
                    fn = None if p is None else job(p)
                    if fn is not None:
                        del waiting[k]
                        ready.append((fn, p))

            def feed() -> None:
                """Submit ready points: all of them to a caller's executor; to the local
                pool, one per worker and a second while more than one is left, so that a
                worker has its next point queued while this process computes one of its
                own (and the last one is this process's rather than a queued worker's)."""
                while ready and (not own or len(running) < pool_size
                                 or (len(running) < 2 * pool_size and len(ready) > 1)):
                    fn, p = ready.popleft()
                    running[ex.submit(_run_point, fn, p, recipes)] = p

            def finished(rec: PointResult) -> None:
                nonlocal done
                keep(rec)
                done += 1
                bar.update(done, f"{done}/{len(todo)}")
                if forest is not None:
                    # below a failed point, its children's seed is further up
                    release(forest.children[point_key(rec.point)])

            release(list(waiting))
            try:
                while running or ready:
                    feed()
                    if own and ready:  # this process's own point; then collect, not wait
                        finished(_run_point(*ready.popleft()))
                        over, _ = cf.wait(running, timeout=0)
                    else:
                        over, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                    for fut in over:
                        running.pop(fut)
                        try:
                            rec = fut.result()
                        except cf.process.BrokenProcessPool as exc:
                            raise _pool_broke(exc, running, keep, done, len(todo), st) from None
                        finished(rec)
            except BaseException:
                for fut in running:
                    fut.cancel()
                if own:
                    ex.shutdown(wait=False, cancel_futures=True)
                raise
        if own:
            ex.shutdown()
    if waiting:  # every seed comes before its points (checked by _Forest)
        raise AssertionError(f"{len(waiting)} seeded points never became ready")
    return results, len(todo)


def _pool_broke(exc, running: dict, keep, done: int, total: int, st) -> WorkerError:
    """Keep whatever else finished before the pool broke; the error that says so."""
    kept = done
    for f in running:
        if f.done() and not f.cancelled() and f.exception() is None:
            keep(f.result())
            kept += 1
    return WorkerError(
        f"a worker process of the sweep died ({exc}); {kept} points of {total} finished"
        + (f" and are kept in {st.path}: run the same sweep again to continue"
           if st is not None else "")
    )
