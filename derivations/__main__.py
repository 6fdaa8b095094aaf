"""Check every derivation and regenerate casvoice/_generated/ (``python -m derivations``)."""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

from . import MODULES
from ._emit import write


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    only = set(argv) or set(MODULES)
    for name in MODULES:
        if name not in only:
            continue
        t0 = time.perf_counter()
        mod = importlib.import_module(f"derivations.{name}")
        mod.check()
        path = write(name, Path(mod.__file__), mod.derive(), getattr(mod, "CONSTANTS", {}))
        print(
            f"{name}: checks passed, wrote {path.relative_to(Path.cwd()) if path.is_relative_to(Path.cwd()) else path}"
            f" ({time.perf_counter() - t0:.1f} s)"
        )
        if hasattr(mod, "report"):
            print("  " + mod.report().replace("\n", "\n  "))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
