"""The report as one self-contained HTML page: inline style, figures embedded as PNG data, no
script and no network."""

from __future__ import annotations

import base64
import html

from .core import Report, Row, Section

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 62em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.verdict { font-weight: 600; padding: 0.3em 0.6em; border-radius: 4px; display: inline-block; }
.reproduced { background: #e3f4e3; } .differs { background: #fff1d6; }
.failed { background: #fbe0e0; } .not-compared { background: #eee; }
figure { margin: 1em 0; } figure img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #555; }
.header td { text-align: left; }
"""


def _num(v) -> str:
    if v is None:
        return "–"
    return f"{v:.4g}"


def _row(r: Row) -> str:
    passed = {True: "yes", False: "no", None: "–"}[r.passed]
    def scheme(v):  # an empty scheme cell says why, where the row says
        return _num(v) if v is not None or not r.schemes else f"– ({html.escape(r.schemes)})"

    cells = [html.escape(f"{r.quantity} ({r.unit})" if r.unit else r.quantity),
             _num(r.thesis), _num(r.thesis_code), scheme(r.thesis_scheme), scheme(r.accurate),
             html.escape(f"{r.difference_text()} vs {r.reference[0]} "
                         f"({_num(r.reference[1])})"),
             html.escape(r.tolerance_text()), passed]
    return "<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>"


def _section(s: Section) -> str:
    parts = [f'<h2 id="{html.escape(s.key)}">{html.escape(s.title)}</h2>']
    if s.summary:
        parts.append(f"<p>{html.escape(s.summary)}</p>")
    cls = s.verdict.replace(" ", "-")
    parts.append(f'<p class="verdict {cls}">{html.escape(s.verdict_text())}</p>')
    if s.rows:
        parts.append("<table><tr><th>quantity</th><th>thesis (printed)</th><th>thesis code</th>"
                     "<th>casvoice, thesis scheme</th><th>casvoice, accurate</th>"
                     "<th>difference</th><th>tolerance</th><th>within</th></tr>")
        parts += [_row(r) for r in s.rows]
        parts.append("</table>")
    for f in s.figures:
        data = base64.b64encode(f.png).decode("ascii")
        parts.append(f'<figure><img alt="{html.escape(f.caption)}" '
                     f'src="data:image/png;base64,{data}"><figcaption>'
                     f"{html.escape(f.caption)}</figcaption></figure>")
    parts.append(f"<p><small>{s.seconds:.1f} s</small></p>")
    return "\n".join(parts)


def render(report: Report) -> str:
    """The page's HTML text."""
    h = report.header
    head = "".join(f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>"
                   for k, v in h.items())
    counts = {}
    for s in report.sections:
        counts[s.verdict] = counts.get(s.verdict, 0) + 1
    summary = ", ".join(f"{n} {v}" for v, n in counts.items())
    toc = "".join(f'<li><a href="#{html.escape(s.key)}">{html.escape(s.title)}</a>: '
                  f"{html.escape(s.verdict)}</li>" for s in report.sections)
    body = "\n".join(_section(s) for s in report.sections)
    mode = "quick (shorter runs, fewer tubes)" if report.quick else "full"
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<title>casvoice: the thesis reproduced</title>"
        f"<style>{_STYLE}</style></head><body>"
        "<h1>casvoice: Aalto (2009) reproduced, result by result</h1>"
        f"<p>Each section computes its figure now and compares casvoice (thesis scheme and "
        f"accurate scheme) with the thesis' printed value and with the thesis' own code run "
        f"in GNU Octave, within the tolerance it states. Run: {mode}, "
        f"{report.seconds:.1f} s; {html.escape(summary)}.</p>"
        f'<table class="header">{head}</table><ul>{toc}</ul>{body}</body></html>\n'
    )
