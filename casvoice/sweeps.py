"""Parameter sweeps: many independent runs on a process pool, kept as they finish.

``run_sweep(task, points, store)`` calls ``task(**point)`` for every point, in worker
processes (a local ``ProcessPoolExecutor``, or any ``concurrent.futures.Executor`` you pass,
such as ``dask.distributed.Client(...).get_executor()``). Each finished point is appended at
once to a JSON Lines file, so

* a point that fails (a :class:`~casvoice.errors.CasvoiceError` or any other exception) is
  recorded with its error class and message, and the sweep goes on;
* an interrupted sweep (Ctrl-C, a killed job) keeps every point it finished, and running the
  same sweep again with the same file computes only what is missing.

The file's first line names the sweep (``meta``: the task and its fixed settings); a rerun
with different settings is refused rather than mixed in. Worker processes load the compiled
functions from the on-disk cache (:mod:`casvoice.engines.compile`), so a sweep compiles once.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import math
import multiprocessing
import os
import time
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from .errors import DataFileError, ParameterError, WorkerError
from .progress import Progress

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
        return {"key": point_key(self.point), "point": self.point, "status": self.status,
                "result": self.result, "error": self.error, "wall_s": self.wall_s}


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


class SweepStore:
    """An append-only JSON Lines file of :class:`PointResult` records after a header line.

    Each record is written with one ``write`` and flushed to disk before the next point is
    taken. A last line cut short by an interruption is dropped (with a warning) and its
    point run again; any other malformed line is an error naming the line. One sweep at a
    time per file: two processes appending to the same file are not coordinated.
    """

    def __init__(self, path, meta: dict):
        self.path = Path(path)
        self.meta = json.loads(json.dumps(meta))  # as it will read back
        self.records: dict[str, PointResult] = {}
        if self.path.exists() and self.path.stat().st_size > 0:
            self._read()
        if not self.path.exists() or self.path.stat().st_size == 0:  # new, or a cut header
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._write_line({"format": FORMAT, "meta": self.meta})

    def _read(self) -> None:
        lines = self.path.read_text().split("\n")
        complete = lines[-1] == ""  # the file ends with a newline
        lines = lines[:-1] if complete else lines
        for i, line in enumerate(lines):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                if i == len(lines) - 1 and not complete:
                    warnings.warn(f"{self.path}: ignoring the cut-off last line {i + 1} (an "
                                  "interrupted write); that point is run again",
                                  RuntimeWarning, stacklevel=3)
                    self._truncate_last_line()
                    return
                raise DataFileError(f"{self.path}: line {i + 1} is not JSON; the sweep file "
                                    "is damaged (delete it or pass another file)") from None
            if i == 0:
                if rec.get("format") != FORMAT:
                    raise DataFileError(f"{self.path}: not a casvoice sweep file (its first "
                                        f"line has no \"format\": \"{FORMAT}\")")
                if rec.get("meta") != self.meta:
                    raise DataFileError(
                        f"{self.path} holds a different sweep ({rec.get('meta')}), not "
                        f"{self.meta}; pass another file, or delete it to start again")
                continue
            try:
                self.records[rec["key"]] = PointResult(rec["point"], rec["status"],
                                                       rec.get("result"), rec.get("error"),
                                                       rec.get("wall_s", 0.0))
            except (KeyError, TypeError):
                raise DataFileError(f"{self.path}: line {i + 1} is not a sweep record "
                                    "(needs key, point, status)") from None

    def _truncate_last_line(self) -> None:
        data = self.path.read_bytes()
        self.path.write_bytes(data[: data.rfind(b"\n") + 1])

    def _write_line(self, obj: dict) -> None:
        line = json.dumps(obj, allow_nan=True) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def append(self, rec: PointResult) -> None:
        self._write_line(rec.to_json())
        self.records[point_key(rec.point)] = rec


def _run_point(task: Callable[..., dict], point: dict) -> PointResult:
    """Worker side: run one point, turning any exception into a failed record."""
    t0 = time.perf_counter()
    try:
        result = task(**point)
        if not isinstance(result, dict):
            raise TypeError(f"a sweep task must return a dict, got {type(result).__name__}")
        json.dumps(result, allow_nan=True)  # fail here, not when writing the store
        return PointResult(point, "ok", result=result, wall_s=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a failed point is data, not a crash
        return PointResult(point, "failed", error={"type": type(exc).__name__,
                                                   "message": str(exc)},
                           wall_s=time.perf_counter() - t0)


# Thread pools of the numerical libraries, set to one thread in the workers: each worker
# is one process already, and a 2-core machine with two workers × two OpenBLAS threads ran
# a straight-tube sweep 3× slower (small dense eigenproblems thrash).
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _single_threaded_children():
    """Environment for the workers spawned inside: one thread per library, unless the user
    set otherwise."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_sweep(
    task: Callable[..., dict],
    points: Iterable[dict],
    store: str | os.PathLike | None = None,
    *,
    meta: dict | None = None,
    workers: int | None = None,
    executor: cf.Executor | None = None,
    retry_failed: bool = False,
    progress: bool | None = None,
    label: str = "sweep",
) -> SweepResult:
    """Run ``task(**point)`` for every point; returns a :class:`SweepResult`.

    task : a module-level function (it is pickled to the workers) returning a dict of
        JSON-serialisable values
    points : dicts of JSON-serialisable values (numbers, strings); duplicates run once
    store : JSON Lines file; points already in it are not run again (failed ones only with
        ``retry_failed``). ``None`` keeps results in memory only.
    meta : what identifies the sweep besides its points (task settings); stored in the
        file's header and checked on resume. Defaults to the task's qualified name.
    workers : processes of the local pool (default: CPU count; 1 runs in this process)
    executor : a ``concurrent.futures.Executor`` to use instead of a local pool (e.g. dask's
        ``client.get_executor()``); the caller owns its lifetime
    progress : progress bar on stderr (default: on a terminal, for sweeps over 2 s)

    Ctrl-C stops the sweep: finished points are in the store, pending ones are cancelled,
    and ``KeyboardInterrupt`` propagates.
    """
    points = [dict(p) for p in points]
    for p in points:
        try:
            point_key(p)
        except TypeError as exc:
            raise ParameterError(f"sweep point {p!r} is not JSON-serialisable: {exc}") from None
    if meta is None:
        fn = getattr(task, "func", task)  # functools.partial: name the function
        meta = {"task": f"{fn.__module__}.{fn.__qualname__}"}
    st = SweepStore(store, meta) if store is not None else None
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

    def keep(rec: PointResult) -> None:
        results[point_key(rec.point)] = rec
        if st is not None:
            st.append(rec)

    n_workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if n_workers < 1:
        raise ParameterError(f"workers = {workers} must be at least 1")
    with Progress(len(todo), label, enabled=progress) as bar:
        if executor is None and (n_workers == 1 or len(todo) <= 1):
            for i, p in enumerate(todo):
                keep(_run_point(task, p))
                bar.update(i + 1, f"{i + 1}/{len(todo)}")
        else:
            own = executor is None
            ex = executor or cf.ProcessPoolExecutor(
                max_workers=min(n_workers, len(todo)),
                # spawn: workers start clean (no inherited CasADi state), as on every platform
                mp_context=multiprocessing.get_context("spawn"),
            )
            with _single_threaded_children():  # workers start at submit
                futures = [ex.submit(_run_point, task, p) for p in todo]
            kept: set = set()
            try:
                for i, fut in enumerate(cf.as_completed(futures)):
                    try:
                        rec = fut.result()
                    except cf.process.BrokenProcessPool as exc:
                        # keep whatever else finished before the pool broke, then report
                        for f in futures:
                            if (f not in kept and f.done() and not f.cancelled()
                                    and f.exception() is None):
                                keep(f.result())
                                kept.add(f)
                        raise WorkerError(
                            f"a worker process of the sweep died ({exc}); {len(kept)} "
                            f"points of {len(todo)} finished"
                            + (f" and are kept in {store}: run the same sweep again to "
                               "continue" if store else "")) from None
                    keep(rec)
                    kept.add(fut)
                    bar.update(i + 1, f"{i + 1}/{len(todo)}")
            except BaseException:
                for fut in futures:
                    fut.cancel()
                if own:
                    ex.shutdown(wait=False, cancel_futures=True)
                raise
            if own:
                ex.shutdown()
    return SweepResult([results[point_key(p)] for p in points], computed=len(todo), meta=meta)
