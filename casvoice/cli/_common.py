"""Helpers shared by the subcommand modules: JSON output and KEY=VALUE parsing."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..errors import ParameterError


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def emit(result: dict, as_json: bool, text: str | None = None) -> None:
    """Print ``result`` as one JSON object (``--json``) or as the human-readable ``text``."""
    if as_json:
        json.dump(result, sys.stdout, default=_default)
        sys.stdout.write("\n")
    else:
        if text is None:
            text = "\n".join(f"{k}: {v}" for k, v in result.items())
        print(text)


def parse_assignments(items: list[str] | None) -> dict[str, float]:
    """``["k11=100", "g=2e-4"]`` → ``{"k11": 100.0, "g": 2e-4}`` with clear errors."""
    out: dict[str, float] = {}
    for item in items or []:
        if "=" not in item:
            raise ParameterError(f"--set expects PARAM=VALUE, got {item!r}")
        key, _, val = item.partition("=")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            raise ParameterError(f"--set {key}: {val!r} is not a number") from None
    return out


def atomic_path(path: Path) -> tuple[int, str]:
    """A temporary file beside ``path`` with the permissions a plain ``open`` would give."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=path.suffix + ".part")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    return fd, tmp


def save_figure(fig, path: Path) -> None:
    """Save ``fig`` atomically (no half-written image is ever left) and close it."""
    import matplotlib.pyplot as plt

    fd, tmp = atomic_path(path)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
