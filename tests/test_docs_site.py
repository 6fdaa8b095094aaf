"""The documentation site's sources (docs/conf.py, docs/_ext/casvoice_docs.py), checked
without building it: every page is in the table of contents, the getting-started page
agrees with the README and its example runs, and the docstring conversion makes valid rST."""

import ast
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _toctree() -> list[tuple[str, list[str]]]:
    # read from conf.py's source: importing it would change this process's environment
    tree = ast.parse((DOCS / "conf.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                getattr(t, "id", None) == "casvoice_toctree" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("docs/conf.py defines no casvoice_toctree")


def test_every_page_and_notebook_is_in_the_table_of_contents_once():
    listed = [doc for _, docs in _toctree() for doc in docs]
    assert len(listed) == len(set(listed))
    pages = {p.stem for p in DOCS.glob("*.md")} | {p.stem for p in DOCS.glob("*.rst")}
    notebooks = {f"notebooks/{p.stem}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    notebooks |= {"notebooks/README"}  # the notebooks' own index page
    assert len(notebooks) >= 8 and len(pages) >= 20
    assert (pages | notebooks) - {"index"} == set(listed)
    # the notebooks reach the site through the link docs/notebooks -> ../notebooks
    assert (DOCS / "notebooks").resolve() == (ROOT / "notebooks").resolve()


def _blocks(path: Path, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)


def test_the_getting_started_quick_start_is_the_readmes():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quick = readme.split("## Quick start", 1)[1].split("## ", 1)[0]
    lines = re.search(r"```\n(.*?)```", quick, flags=re.S).group(1)
    assert lines.count("python -m pip install") == 2
    assert lines in _blocks(DOCS / "getting-started.md", "")


def test_the_getting_started_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    (block,) = _blocks(DOCS / "getting-started.md", "python")
    exec(compile(block, "getting-started.md", "exec"), {})
    first = capsys.readouterr().out.splitlines()[0]
    # the thesis' reference glottis oscillates at about 118 Hz
    assert float(re.match(r"F0 = ([\d.]+) Hz", first).group(1)) == pytest.approx(118, abs=1)
    assert (tmp_path / "voice.png").stat().st_size > 10_000


@pytest.fixture
def docstring_lines():
    pytest.importorskip("sphinx")
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        from casvoice_docs import docstring_lines
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    return docstring_lines


def _rst_messages(lines: list[str]):
    """The doctree of plain docutils (Sphinx's :class: role stood in for) and its warnings."""
    from docutils import nodes
    from docutils.core import publish_doctree
    from docutils.parsers.rst import roles
    from docutils.utils import Reporter

    roles.register_generic_role("class", nodes.literal)
    doctree = publish_doctree("\n".join(lines), settings_overrides={
        "report_level": Reporter.SEVERE_LEVEL + 1, "halt_level": Reporter.SEVERE_LEVEL + 1})
    return doctree, [m for m in doctree.findall(nodes.system_message)
                     if m["level"] >= Reporter.WARNING_LEVEL]


def test_a_plain_parameter_list_becomes_valid_rst(docstring_lines):
    doc = ["Read a file.", "",
           "channel : the channel, 0-based; ``None`` the mean (a note", "    says so)",
           "start, end : the span (s)", "tol : stop below tol·(1 + |y|_∞)",
           "f0_hz: the fundamental frequency (Hz); NaN if", "    steady",
           "events : user :class:`EventFunction`s",
           "Raises :class:`ParameterError` for ``a|b``.", "",
           "A literal block::", "", "    x : not an entry |y|", "", "The end."]
    _, before = _rst_messages(doc)
    assert before  # as written it is not valid rST
    lines = docstring_lines(doc)
    doctree, after = _rst_messages(lines)
    assert after == []
    items = [item.astext() for item in doctree.findall() if item.tagname == "list_item"]
    assert [i.split(" : ")[0] for i in items] == ["channel", "start, end", "tol", "f0_hz",
                                                   "events"]
    assert items[0].endswith("(a note\nsays so)") and "|y|_∞" in items[2]
    assert items[4].endswith("EventFunctions")
    text = doctree.astext()
    assert "a|b" in text and "x : not an entry |y|" in text


def test_the_glottis_parameters_are_listed_with_their_units():
    pytest.importorskip("sphinx")
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        from casvoice_docs import field_lines
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    import casvoice as cv

    lines = field_lines(cv.GlottisParameters)
    doctree, messages = _rst_messages(lines)
    assert messages == []
    terms = [t.astext() for t in doctree.findall() if t.tagname == "term"]
    assert [t.split(" : ")[0] for t in terms] == list(cv.GlottisParameters.names()) + [
        "physiological"]
    text = doctree.astext()
    assert "subglottal pressure above ambient (Pa); at most 5000 Pa unless" in text
    assert field_lines(cv.PulseMetrics) == []  # no field documented in its metadata
