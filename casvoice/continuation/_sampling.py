"""Two small pieces the Poincaré maps share: calling a CasADi Function through its zero-copy
buffers, and the smallest value of a sampled signal refined between its samples."""

from __future__ import annotations

import casadi as ca
import numpy as np


class Buffered:
    """A Function called through CasADi's zero-copy buffers, dense outputs as NumPy arrays:
    in a loop over steps the DM conversions of a plain call would cost more than the step."""

    def __init__(self, f: ca.Function):
        self.names = [f.name_out(i) for i in range(f.n_out())]
        self.args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self.outs = [np.zeros(f.size_out(i), order="F") for i in range(f.n_out())]
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self.outs):
            self._buf.set_res(i, memoryview(o.reshape(-1, order="F")))

    def __call__(self, *args):
        for a, v in zip(self.args, args):
            a[:] = v
        self._eval()
        return [o.copy() for o in self.outs]

    def named(self, *args) -> dict:
        """The outputs by the Function's output names."""
        return dict(zip(self.names, self(*args)))


class SampledMinimum:
    """The smallest local minimum of a signal fed one sample at a time (equally spaced, as the
    accurate scheme's fixed steps are), refined by the parabola through it and its two
    neighbours: smooth in the orbit's parameters, as a grazing function must be."""

    def __init__(self):
        self.prev = self.prev2 = None
        self.lows: list[tuple[float, float, float]] = []

    def add(self, value: float) -> None:
        p, p2 = self.prev, self.prev2
        if p is not None and p2 is not None and p <= p2 and p <= value:
            self.lows.append((p, p2, value))
        self.prev2, self.prev = p, value

    def value(self, fallback: float) -> float:
        """The refined minimum, or ``fallback`` where no local minimum was seen."""
        if not self.lows:
            return fallback
        v, a, b = min(self.lows)
        den = a - 2 * v + b
        return float(v - (b - a) ** 2 / (8 * den)) if den > 0 else float(v)
