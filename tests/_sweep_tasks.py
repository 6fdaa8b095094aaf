"""Module-level tasks for the sweep-runner tests (worker processes import them by name)."""

import os
import time
from pathlib import Path

from casvoice.errors import ParameterError


def square(x):
    """x² — or a ParameterError for negative x (a point that fails)."""
    if x < 0:
        raise ParameterError(f"x = {x} must be non-negative")
    return {"y": x * x, "pid": os.getpid()}


def interrupt_at(x, stop=3):
    """Like :func:`square`, but a Ctrl-C arrives while point ``stop`` runs."""
    if x == stop:
        raise KeyboardInterrupt
    return {"y": x * x}


def crash_at(x, stop=2):
    """The worker process dies (as if killed) at point ``stop``."""
    if x == stop:
        os._exit(3)
    return {"y": x * x}


def not_a_dict(x):
    return x


def note_pid_and_sleep(x, pid_dir, seconds=30.0):
    """Write this worker's pid to ``pid_dir/<pid>``, then sleep (a slow point)."""
    Path(pid_dir, str(os.getpid())).write_text(str(x))
    time.sleep(seconds)
    return {"y": x}


def store_is_locked(x, path):
    """Whether the sweep file ``path`` is locked while this point runs (the sweep's lock)."""
    import fcntl

    with open(path, "rb") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return {"locked": True}
        fcntl.flock(f, fcntl.LOCK_UN)
    return {"locked": False}


def accumulate(x, previous=None, fail_at=None):
    """A chained point: the running sum of the x's so far (fails at ``fail_at``)."""
    if x == fail_at:
        raise ValueError(f"no point at {x}")
    return {"sum": x + (0 if previous is None else previous["sum"])}


def blas_threads(x):
    """The most threads any loaded BLAS would use in this process, and which process."""
    from threadpoolctl import threadpool_info

    counts = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    return {"threads": max(counts, default=1), "pid": os.getpid()}
