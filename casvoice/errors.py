"""Exceptions raised by casvoice.

Every error names the offending quantity and, where possible, the fix. The CLI maps
:class:`CasvoiceError` (and subclasses) to exit status 2.
"""

from __future__ import annotations


class CasvoiceError(Exception):
    """Base class of all casvoice errors (user-facing, exit status 2 in the CLI)."""


class ParameterError(CasvoiceError, ValueError):
    """A model parameter is unknown or non-physical (names the parameter and its bounds)."""


class GeometryError(CasvoiceError, ValueError):
    """A vocal-tract geometry is invalid (names the quantity and the arc length where it fails)."""


class DataFileError(CasvoiceError, ValueError):
    """A data file cannot be read or parsed (names the file and line)."""


class StepSizeError(CasvoiceError):
    """The time step violates the switching-threshold condition of the thesis scheme (spec §4).

    Attributes
    ----------
    dt : float
        The step used (s).
    suggested_dt : float
        A step that would satisfy the condition for the observed closing speed (s).
    """

    def __init__(self, message: str, dt: float, suggested_dt: float):
        super().__init__(message)
        self.dt = dt
        self.suggested_dt = suggested_dt


class DivergenceError(CasvoiceError):
    """A simulation produced NaN/inf or left the physical state space."""

    def __init__(self, message: str, time: float | None = None):
        super().__init__(message)
        self.time = time


class LevelLostError(CasvoiceError):
    """A periodic orbit's level section ΔW1 = L is no longer crossed: the oscillation does
    not span the level any more (it shrinks towards a Hopf point, or moved away). A branch
    that meets it may go on on a new level through its last orbit."""


class NoRealSolutionError(CasvoiceError):
    """An inverse problem (e.g. stiffness for target frequencies) has no real solution."""


class MissingExtraError(CasvoiceError, ImportError):
    """An optional dependency (extra) is needed, e.g. ``pip install casvoice[vtl]``."""


class WorkerError(CasvoiceError):
    """A sweep's worker process died (killed, out of memory, crashed); finished points are
    kept in the sweep file and a rerun continues from them."""


class StoreLockedError(CasvoiceError):
    """Another sweep holds the lock of this sweep file and is writing it: wait for it to
    finish, or pass another file.

    Attributes
    ----------
    path : str
        The sweep file.
    pid : int or None
        The process holding the lock, where the platform tells (Linux), else ``None``.
    """

    def __init__(self, message: str, path: str | None = None, pid: int | None = None):
        super().__init__(message)
        self.path = path
        self.pid = pid
