"""The report's data: a comparison row, a section, the report, and running the sections.

A :class:`Row` compares one quantity: the thesis' printed value, its own code's value on the
same input (where it is known), casvoice's under the thesis scheme and under the accurate one.
Its verdict is computed against its reference (the thesis code's value where it is known, else
the printed one) within a stated tolerance, absolute or relative. A :class:`Section` holds
rows and figures; its verdict is ``reproduced`` when every row is, else ``differs``, with the
rows that do and the section's explanation. A section that raises is kept as ``failed``,
with its reason, and the report goes on.
"""

from __future__ import annotations

import io
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

#: Why a row has no value under either time-stepping scheme: it is computed without one.
NOT_STEPPED = "no time stepping: one value for both schemes"
#: ... or under the accurate scheme only.
ACCURATE_ONLY = "accurate scheme only"
#: ... or from a recording, not a simulation.
RECORDING = "a recording: no simulation"


@dataclass
class Row:
    """One compared quantity; values in ``unit`` (None: not known). ``tolerance`` is
    absolute in ``unit``, or relative when ``relative`` (a fraction); ``other``: (name,
    value) of another reference than the thesis, e.g. ``("EGG", 0.65)``; ``schemes``: why a
    scheme's column is empty where it is (e.g. :data:`NOT_STEPPED`), shown in that cell."""

    quantity: str
    unit: str
    thesis: float | None = None
    thesis_code: float | None = None
    thesis_scheme: float | None = None
    accurate: float | None = None
    tolerance: float = 0.01
    relative: bool = True
    other: tuple[str, float] | None = None
    schemes: str | None = None

    @property
    def reference(self) -> tuple[str, float | None]:
        """The value compared with: ``other`` (a named independent truth, e.g. the EGG's)
        where given, else the thesis code's where known, else the thesis'."""
        if self.other is not None:
            return self.other
        if _known(self.thesis_code):
            return "thesis code", self.thesis_code
        return "thesis", self.thesis

    @property
    def value(self) -> tuple[str, float | None]:
        """casvoice's value compared: the thesis scheme's where known (the same algorithm as
        the reference), else the accurate scheme's."""
        if _known(self.thesis_scheme):
            return "thesis scheme", self.thesis_scheme
        return "accurate scheme", self.accurate

    @property
    def difference(self) -> float | None:
        """value − reference (relative: / |reference|); None where either is unknown."""
        _, ref = self.reference
        _, val = self.value
        if not (_known(ref) and _known(val)):
            return None
        d = val - ref
        return d / abs(ref) if self.relative else d

    @property
    def passed(self) -> bool | None:
        """Within the tolerance (None: nothing to compare)."""
        d = self.difference
        return None if d is None else abs(d) <= self.tolerance

    def tolerance_text(self) -> str:
        """The tolerance as printed; "–" for a row with nothing to compare (no reference),
        whose tolerance is never used."""
        if self.difference is None:
            return "–"
        return (f"±{100 * self.tolerance:g} %" if self.relative
                else f"±{self.tolerance:g} {self.unit}".rstrip())

    def difference_text(self) -> str:
        d = self.difference
        if d is None:
            return "–"
        return f"{100 * d:+.2f} %" if self.relative else f"{d:+.4g} {self.unit}".rstrip()

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "unit": self.unit, "thesis": _json(self.thesis),
                "thesis_code": _json(self.thesis_code),
                "thesis_scheme": _json(self.thesis_scheme), "accurate": _json(self.accurate),
                "reference": self.reference[0], "compared": self.value[0],
                "difference": _json(self.difference), "tolerance": self.tolerance,
                "relative": self.relative, "passed": self.passed, "schemes": self.schemes}


@dataclass
class Figure:
    """A figure rendered to PNG (bytes) with its caption."""

    png: bytes
    caption: str


@dataclass
class Section:
    """One result of the thesis: ``key``, ``title``, what it shows (``summary``), its rows
    and figures; ``explanation``: why it differs where it is known to (with the evidence),
    shown with a ``differs`` verdict; ``failed``: the reason it could not be built."""

    key: str
    title: str
    summary: str = ""
    rows: list[Row] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    explanation: str = ""
    failed: str | None = None
    seconds: float = 0.0

    @property
    def verdict(self) -> str:
        """``failed``, ``reproduced`` (every comparable row within its tolerance),
        ``differs`` (some not) or ``not compared`` (no row had both values)."""
        if self.failed is not None:
            return "failed"
        done = [r.passed for r in self.rows if r.passed is not None]
        if not done:
            return "not compared"
        return "reproduced" if all(done) else "differs"

    def verdict_text(self) -> str:
        """One line: the verdict, the rows that differ and by how much, the explanation."""
        v = self.verdict
        if v == "failed":
            return f"failed: {self.failed}"
        if v == "reproduced":
            n = sum(r.passed is not None for r in self.rows)
            return f"reproduced: {n} of {n} quantities within their tolerances"
        if v == "not compared":
            return "not compared: no quantity has both a reference and a casvoice value"
        off = [f"{r.quantity} {r.difference_text()} (tolerance {r.tolerance_text()})"
               for r in self.rows if r.passed is False]
        return ("differs: " + "; ".join(off)
                + (f". {self.explanation}" if self.explanation else ""))

    def to_dict(self) -> dict:
        return {"key": self.key, "title": self.title, "verdict": self.verdict,
                "verdict_text": self.verdict_text(), "rows": [r.to_dict() for r in self.rows],
                "figures": len(self.figures), "failed": self.failed, "seconds": self.seconds}


@dataclass
class Report:
    """The sections in order, the header (machine, versions, commit, start time) and the
    time taken (s)."""

    sections: list[Section]
    header: dict
    seconds: float
    quick: bool

    @property
    def failed(self) -> list[Section]:
        return [s for s in self.sections if s.verdict == "failed"]

    def to_dict(self) -> dict:
        return {"header": self.header, "quick": self.quick, "seconds": self.seconds,
                "sections": [s.to_dict() for s in self.sections],
                "failed": [s.key for s in self.failed]}


def figure_png(fig, dpi: int = 90) -> bytes:
    """A matplotlib figure as PNG bytes; the figure is closed."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    return buf.getvalue()


def run_section(key: str, title: str, build: Callable[[Section, bool], None],
                quick: bool) -> Section:
    """Build one section with ``build(section, quick)``; an exception (not Ctrl-C) makes it
    ``failed`` with its type and message, and the traceback's last line."""
    s = Section(key, title)
    t0 = time.perf_counter()
    try:
        build(s, quick)
    except Exception as exc:  # a failed section is shown as failed; the report goes on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        s.failed = f"{type(exc).__name__}: {exc} (at {where.name}, line {where.lineno})"
    s.seconds = time.perf_counter() - t0
    return s


def _known(v) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(v)


def _json(v):
    return float(v) if _known(v) else None
