"""A dependency-free progress bar on stderr for long runs and sweeps, and the displays a
caller passes to a run (``simulate(progress=...)``): the display is the caller's, the library
draws none unless asked."""

from __future__ import annotations

import sys
import time

import numpy as np

from .errors import ParameterError


class Progress:
    """``with Progress(total, label) as bar: bar.update(done)``; silent unless enabled.

    ``enabled=None`` shows the bar only on an interactive terminal and only once the run
    has taken more than ``delay`` seconds.
    """

    def __init__(
        self, total: float, label: str = "", enabled: bool | None = None, delay: float = 2.0
    ):
        self.total = max(float(total), 1e-300)
        self.label = label
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.delay = delay if enabled is None else 0.0
        self.t0 = time.perf_counter()
        self.shown = False

    def __enter__(self):
        return self

    def update(self, done: float, extra: str = "") -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.t0
        if elapsed < self.delay:
            return
        frac = min(max(done / self.total, 0.0), 1.0)
        width = 30
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        sys.stderr.write(f"\r{self.label} [{bar}] {100 * frac:5.1f}% {extra} eta {eta:5.1f} s ")
        sys.stderr.flush()
        self.shown = True

    def __exit__(self, *exc):
        if self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()
        return False


class ProgressBar:
    """A display to pass as ``progress=``: a :class:`Progress` bar on stderr for each run.

    ``enabled=None`` draws it only on an interactive terminal and only once the run has
    taken more than ``delay`` seconds (what the command line passes); True draws it always.
    """

    def __init__(self, enabled: bool | None = None, delay: float = 2.0):
        self.enabled = enabled
        self.delay = delay

    def open(self, total: float, label: str = "") -> Progress:
        """The bar of one run of ``total`` (e.g. simulated seconds), labelled ``label``."""
        return Progress(total, label, enabled=self.enabled, delay=self.delay)


class _Callback:
    """A callable ``progress(done, total)`` as a display: called at each update, with
    ``done`` at most ``total``."""

    def __init__(self, fn, total: float):
        self.fn = fn
        self.total = float(total)

    def __enter__(self):
        return self

    def update(self, done: float, extra: str = "") -> None:
        self.fn(min(float(done), self.total), self.total)

    def __exit__(self, *exc):
        return False


def check_progress(progress) -> None:
    """:class:`ParameterError` unless ``progress`` is a display :func:`open_progress` takes."""
    if progress is None or isinstance(progress, (bool, np.bool_)):
        return
    if callable(getattr(progress, "open", None)) or callable(progress):
        return
    raise ParameterError(
        f"progress = {progress!r} must be None or False (no display), True (a bar on "
        "stderr), a ProgressBar (the bar on a terminal, for long runs), or a callable "
        "progress(done, total) (simulated seconds)"
    )


def open_progress(progress, total: float, label: str = ""):
    """The display of one run for a ``progress`` argument, a context with
    ``update(done, extra)``: None or False, none; True, a bar on stderr; an object with
    ``open(total, label)`` such as a :class:`ProgressBar`, what that returns; any other
    callable, called as ``progress(done, total)`` at each update (``done`` ≤ ``total``,
    both in the run's unit: simulated seconds)."""
    check_progress(progress)
    if progress is None or isinstance(progress, (bool, np.bool_)):
        return Progress(total, label, enabled=bool(progress))
    if callable(getattr(progress, "open", None)):
        return progress.open(total, label)
    return _Callback(progress, total)
