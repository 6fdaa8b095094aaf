"""The casvoice site's own Sphinx extension.

* The site's table of contents (``casvoice_toctree`` in conf.py) is appended to the front
  page as hidden toctrees when Sphinx reads it: ``docs/index.md`` stays plain Markdown on
  GitHub, where a toctree directive would show as a code block.
* The docstrings' own conventions made into reStructuredText (``docstring_lines``), so that
  the modules need no rewriting for the site: a run of unindented ``name : text`` lines
  (with indented continuations) outside a numpydoc section is a list of the parameters,
  and ``|x|`` is an absolute value, not a substitution. A name that ``casvoice`` re-exports
  as data takes the ``#:`` comment of the module it is defined in, and a dataclass whose
  fields carry their documentation in their metadata (``GlottisParameters``: the units are
  there) lists them as its parameters.
* ``casvoice report`` runs at build time, in a separate process started when the builder
  starts, so that it runs beside the notebooks; the build waits for it before writing, and
  ``html_extra_path`` puts the page at the site's root as ``casvoice-report.html``. The
  environment variable ``CASVOICE_DOCS_REPORT`` chooses the run: ``full`` (default, about
  2 minutes), ``quick`` (about 20 s) or ``skip`` (a page that says so instead).
"""

from __future__ import annotations

import html
import importlib
import os
import re
import subprocess
import sys
import time
from pathlib import Path

from sphinx.errors import ConfigError
from sphinx.util import logging

logger = logging.getLogger(__name__)

REPORT_FILE = "casvoice-report.html"
REPORT_MODES = {"full": [], "quick": ["--quick"], "skip": None}


def report_mode() -> str:
    """The report's run from ``CASVOICE_DOCS_REPORT`` (default ``full``)."""
    mode = os.environ.get("CASVOICE_DOCS_REPORT", "full").strip().lower()
    if mode not in REPORT_MODES:
        raise ConfigError(f"CASVOICE_DOCS_REPORT={mode!r}: the report's run must be one of "
                          f"{', '.join(REPORT_MODES)} (default full); set it to one of those "
                          "or unset it")
    return mode


# ``name : text``, ``a, b : text`` or ``name = value : text`` at the start of a line: an entry
# of the parameter lists the docstrings write without a numpydoc header; ``name: text`` is one
# too where it has an indented continuation or follows another entry (elsewhere it is prose)
_NAMES = r"\*{0,2}[A-Za-z_]\w*(?:, \*{0,2}[A-Za-z_]\w*)*"
_ENTRY = re.compile(rf"^({_NAMES}(?: = [^:`]+?)?) : (.*)$")
_SHORT_ENTRY = re.compile(r"^([a-z_][a-z0-9_]*): (.*)$")
_LITERAL = re.compile(r"(``.+?``)")
# a role followed by a letter (``:class:`Point`s``) needs an escaped space between them
_ROLE_SUFFIX = re.compile(r"(:[a-z]+:`[^`]+`)(?=\w)")


def _inline(text: str) -> str:
    """``|x|`` as text (the bars escaped outside inline literals) and plural roles."""
    parts = _LITERAL.split(text)
    return "".join(p if i % 2 else _ROLE_SUFFIX.sub(r"\1\\ ", p.replace("|", "\\|"))
                   for i, p in enumerate(parts))


def docstring_lines(lines: list[str]) -> list[str]:
    """The docstring's lines (after numpydoc) with its plain parameter lists as bullet lists
    and its inline text made rST (:func:`_inline`); literal blocks (after ``::``) and
    tables are left as they are."""
    out: list[str] = []
    in_list = literal = False
    literal_indent = 0
    for i, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if literal:
            if not line.strip() or indent > literal_indent:
                out.append(line)
                continue
            literal = False
        if line.rstrip().endswith("::"):
            literal, literal_indent = True, indent
        entry = _ENTRY.match(line)
        if not entry and (short := _SHORT_ENTRY.match(line)):
            after = lines[i + 1] if i + 1 < len(lines) else ""
            if in_list or (after.strip() and after[0].isspace()):
                entry = short
        if entry:
            if not in_list and out and out[-1].strip():
                out.append("")
            in_list = True
            out.append(f"* **{entry.group(1)}** : {_inline(entry.group(2))}")
            continue
        if in_list and line.strip() and indent > 0:
            out.append("  " + _inline(line.strip()))
            continue
        if in_list:
            in_list = False
            if line.strip():
                out.append("")
        table = line.lstrip().startswith(("| ", "+-", "+="))
        out.append(line if table else _inline(line))
    return out


def _lazy_data_doc(name: str) -> list[str] | None:
    """The ``#:`` comment of a data name ``casvoice`` re-exports, in its defining module."""
    from sphinx.pycode import ModuleAnalyzer

    import casvoice

    module, attr = casvoice._LAZY.get(name, (None, None))
    if attr is None:
        return None
    importlib.import_module(module)
    docs = ModuleAnalyzer.for_module(module).find_attr_docs()
    return list(docs.get(("", attr), [])) or None


def field_lines(cls) -> list[str]:
    """A numpydoc-style Parameters list of a dataclass's fields documented in their metadata
    (``doc``, and ``hi``/``unit`` for a physiological upper bound); [] if it has none."""
    import dataclasses

    if not dataclasses.is_dataclass(cls):
        return []
    documented = [f for f in dataclasses.fields(cls) if f.metadata.get("doc")]
    if not documented:
        return []
    out = ["", ":Parameters:", ""]
    for f in documented:
        value = f.default
        default = ("" if value is dataclasses.MISSING else
                   f", default {value:.8g}" if isinstance(value, float) else f", default {value!r}")
        out.append(f"    **{f.name}** : {getattr(f.type, '__name__', f.type)}{default}")
        text = f.metadata["doc"]
        if f.metadata.get("hi") is not None:
            text += (f"; at most {f.metadata['hi']:g} {f.metadata.get('unit', '')} unless "
                     "``physiological=False``")
        out += ["        " + _inline(text), ""]
    return out


def _process_docstring(app, what, name, obj, options, lines):
    if what == "data" and name.startswith("casvoice.") and name.count(".") == 1:
        # an object's type's docstring (a tuple's, an array's) is no documentation of it
        lines[:] = _lazy_data_doc(name.split(".", 1)[1]) or []
    lines[:] = docstring_lines(lines)
    if what == "class":
        lines += field_lines(obj)


def _skip_member(app, what, name, obj, skip, options):
    # a class casvoice re-exports is documented once, at its public path casvoice.NAME
    # (twice would be two descriptions of one canonical name)
    if what == "module" and isinstance(obj, type):
        import casvoice

        if casvoice._LAZY.get(name, (None, None))[1] == name and getattr(
                casvoice, name, None) is obj:
            return True
    return None


def _toctree_markdown(sections) -> str:
    blocks = []
    for caption, docs in sections:
        blocks.append("\n```{toctree}\n:hidden:\n:caption: " + caption + "\n\n"
                      + "\n".join(docs) + "\n```\n")
    return "\n".join(blocks)


def _append_toctree(app, docname, source):
    if docname == app.config.root_doc:
        source[0] += "\n" + _toctree_markdown(app.config.casvoice_toctree)


def _start_report(app):
    mode = report_mode()
    if app.builder.format != "html":
        return
    folder = Path(app.confdir) / "_build" / "report"  # html_extra_path: only the page
    folder.mkdir(parents=True, exist_ok=True)
    out = folder / REPORT_FILE
    out.unlink(missing_ok=True)  # never an earlier build's page in place of this one's
    app.config.html_extra_path.append(str(folder))
    app._casvoice_report = {"mode": mode, "out": out, "proc": None}
    if mode == "skip":
        out.write_text("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
                       "<title>casvoice report: not built</title></head><body><p>This build "
                       "skipped the report (<code>CASVOICE_DOCS_REPORT=skip</code>). Run "
                       "<code>casvoice report --out report.html</code>, or build the site "
                       "without that setting.</p></body></html>\n", encoding="utf-8")
        logger.info("casvoice report: skipped (CASVOICE_DOCS_REPORT=skip)")
        return
    log = (folder.parent / "report.log").open("w", encoding="utf-8")
    cmd = [sys.executable, "-m", "casvoice", "report", "--out", str(out), *REPORT_MODES[mode]]
    logger.info("casvoice report (%s) started: %s", mode, " ".join(cmd[1:]))
    app._casvoice_report.update(
        proc=subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=str(app.confdir)),
        log=log, start=time.perf_counter())


def _wait_for_report(app, env):
    state = getattr(app, "_casvoice_report", None)
    if state is None or state["proc"] is None:
        return
    status = state["proc"].wait()
    state["log"].close()
    seconds = time.perf_counter() - state["start"]  # started to awaited, beside the notebooks
    state["proc"] = None
    log = Path(state["log"].name).read_text(encoding="utf-8")
    if status != 0 or not state["out"].is_file():
        # a failed section is exit 3 and still writes the page: the build says so (and -W
        # fails it); any other status left no page
        tail = "\n".join(log.splitlines()[-15:])
        logger.warning("casvoice report (%s) exited with status %d after %.0f s:\n%s",
                       state["mode"], status, seconds, tail)
        if not state["out"].is_file():
            state["out"].write_text("<!DOCTYPE html><html lang=\"en\"><head><meta "
                                    "charset=\"utf-8\"><title>casvoice report: failed</title>"
                                    f"</head><body><pre>{html.escape(tail)}</pre></body></html>\n",
                                    encoding="utf-8")
        return
    logger.info("casvoice report (%s): %s", state["mode"], log.strip().splitlines()[-1])


def _stop_report(app, exception):
    # a build that failed before it waited for the report does not leave it running
    state = getattr(app, "_casvoice_report", None)
    if state is not None and state["proc"] is not None:
        state["proc"].terminate()
        state["proc"].wait()
        state["log"].close()


def setup(app):
    app.add_config_value("casvoice_toctree", [], "env")
    app.connect("source-read", _append_toctree)
    # after numpydoc's handler (priority 500): it has made its sections by then
    app.connect("autodoc-process-docstring", _process_docstring, priority=600)
    app.connect("autodoc-skip-member", _skip_member)
    app.connect("builder-inited", _start_report)
    app.connect("env-updated", _wait_for_report)
    app.connect("build-finished", _stop_report)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
