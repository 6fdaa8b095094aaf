"""A dependency-free progress bar on stderr for long runs and sweeps."""

from __future__ import annotations

import sys
import time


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
