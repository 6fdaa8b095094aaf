"""Helpers shared by the subcommand modules: JSON output and KEY=VALUE parsing."""

from __future__ import annotations

import json
import sys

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
