"""``casvoice report``: the thesis reproduced, result by result, in one self-contained HTML
page (issue 20). :func:`build_report` runs the sections of :mod:`.thesis_results` (each computes
its figure and its comparison rows now, :mod:`.core`), :func:`~.html.render` writes the page.
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
import time
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import casadi
import numpy
import scipy

from ..errors import ParameterError
from .core import Figure, Report, Row, Section, run_section
from .html import render
from .thesis_results import SECTIONS

__all__ = ["Figure", "Report", "Row", "Section", "build_report", "render", "SECTIONS"]


def _commit() -> str:
    """The checkout's commit (and "+changes" when its tree differs), or "not a checkout"."""
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        if rev.returncode != 0:
            return "not a checkout"
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10).stdout.strip()
        return rev.stdout.strip() + (" +changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "not a checkout"


def header() -> dict:
    """The machine, the versions, the commit and the start time."""
    try:
        version = metadata.version("casvoice")
    except metadata.PackageNotFoundError:
        version = "not installed"
    return {"machine": f"{platform.machine()}, {platform.processor() or platform.system()}, "
                       f"{os.cpu_count()} CPUs",
            "python": platform.python_version(), "casvoice": version,
            "casadi": casadi.__version__, "numpy": numpy.__version__,
            "scipy": scipy.__version__, "commit": _commit(),
            "started": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}


def build_report(quick: bool = False, only=None, progress=None, map_store=None) -> Report:
    """Run the sections (``only``: their keys, default all) in order; ``progress(key,
    title)`` before each. A section that raises is kept as failed, with its reason.
    ``map_store``: the regime map's store (.jsonl), read and completed instead of computing
    the whole map (a store of another grid fails the section, naming it)."""
    t0 = time.perf_counter()
    head = header()
    keys = [k for k, _, _ in SECTIONS]
    unknown = [k for k in (only or ()) if k not in keys]
    if unknown:
        raise ParameterError(f"unknown report section(s) {', '.join(unknown)}; known: "
                             f"{', '.join(keys)}")
    sections = []
    for key, title, build in SECTIONS:
        if only and key not in only:
            continue
        if progress is not None:
            progress(key, title)
        if key == "map" and map_store is not None:
            build = functools.partial(build, store=map_store)
        sections.append(run_section(key, title, build, quick))
    return Report(sections, head, time.perf_counter() - t0, quick)
