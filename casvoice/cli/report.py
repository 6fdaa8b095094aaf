"""``casvoice report [--out report.html] [--quick]``: the thesis reproduced in one
self-contained HTML page (issue 20 item 1; :mod:`casvoice.report`).

Each section computes its figure now and compares casvoice (thesis scheme and accurate scheme)
with the thesis' printed value and the thesis' own code's, within the tolerance it states,
and says ``reproduced``, ``differs`` (with the rows that do) or ``failed`` (with the reason).

JSON contract (``--json``): ``{"header": {"machine", "python", "casvoice", "casadi",
"numpy", "scipy", "commit", "started"}, "quick": bool, "seconds": s, "sections": [{"key",
"title", "verdict", "verdict_text", "rows": [{"quantity", "unit", "thesis", "thesis_code",
"thesis_scheme", "accurate", "reference", "compared", "difference", "tolerance",
"relative", "passed"}, ...], "figures": int, "failed": str|null, "seconds": s}, ...],
"failed": [key, ...], "out": path|null}``.

``--out`` is checked before any work (a missing or read-only folder: exit 2) and written at
once, whole (an interrupted report leaves no half-written file). A section that fails is
shown as failed with its reason and the rest still builds: exit 3, with the failed sections
named on stderr.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import ParameterError
from ._common import Outputs, check_output_path, emit


def register(sub) -> None:
    p = sub.add_parser(
        "report",
        help="the thesis reproduced: one self-contained HTML page, a section per result "
        "(figure, the thesis' value, its code's, casvoice's, the difference, a verdict)",
    )
    p.add_argument("--out", type=Path, default=Path("report.html"), metavar="FILE.html",
                   help="the page to write (default report.html)")
    p.add_argument("--quick", action="store_true",
                   help="shorter runs: about 30 s in all instead of about 3 minutes on 2 "
                   "cores, with the compiled code cached (a first run compiles for 1-2 "
                   "minutes more). A section that differs from the thesis is a result (exit "
                   "0); one that cannot be built is failed (exit 3)")
    p.add_argument("--only", default=None, metavar="KEY,...",
                   help="only these sections (keys: glottis, asymmetry, fant, stiffness, "
                   "table3.1, table4.1, fig4.2, fig4.3, fig4.1, tubes, map, fig5.1, egg)")
    p.add_argument("--map-store", type=Path, default=None, metavar="FILE.jsonl",
                   help="read set 2's regime map from this map store (casvoice map --out), "
                   "computing only the points it lacks and adding them to it")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_report)


def _report(args) -> int:
    from ..report import build_report, render

    folder = args.out.parent
    if not folder.is_dir():
        raise ParameterError(f"--out {args.out}: the folder {folder} does not exist; create it "
                             "or name a file in an existing folder")
    if not os.access(folder, os.W_OK):
        raise ParameterError(f"--out {args.out}: the folder {folder} is not writable; name a "
                             "file in a folder you can write")
    outputs = Outputs()
    outputs.add(args.out, "--out", (".html", ".htm"))
    if args.map_store is not None:  # appended to as points finish
        check_output_path(args.map_store, "--map-store", (".jsonl",))
    only = None if args.only is None else [k.strip() for k in args.only.split(",") if k.strip()]

    def say(key, title):
        print(f"casvoice report: {title}", file=sys.stderr, flush=True)

    with outputs:
        report = build_report(quick=args.quick, only=only, progress=say,
                              map_store=args.map_store)
        text = render(report)
        outputs.write(args.out, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    out = {**report.to_dict(), "out": str(args.out)}
    lines = [f"{s.title}: {s.verdict_text()}" for s in report.sections]
    lines.append(f"wrote {args.out} ({report.seconds:.1f} s)")
    emit(out, args.json, "\n".join(lines))
    if report.failed:
        print("casvoice report: failed sections: "
              + "; ".join(f"{s.key} ({s.failed})" for s in report.failed), file=sys.stderr)
        return 3
    return 0
