"""Sphinx configuration of the casvoice documentation site.

Build (warnings are errors)::

    python -m pip install -e ".[docs]"
    python -m sphinx -W --keep-going -b html docs docs/_build/html

The topic pages are the Markdown files of this folder, the same ones browsed on GitHub (MyST
reads them as they are); the notebooks (``docs/notebooks`` is a symbolic link to
``../notebooks``) are executed at every build; ``casvoice report`` runs at build time
(``docs/_ext/casvoice_docs.py``). Environment variables:

* ``CASVOICE_DOCS_REPORT`` = ``full`` (default), ``quick`` or ``skip``: the report's run;
* ``CASVOICE_FAST`` = ``1`` for the notebooks' short runs (default: the full runs, ``0``).
"""

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# Document and run this checkout's casvoice, not another installed copy: autodoc imports it
# from sys.path, the notebooks' kernels (separate processes) from PYTHONPATH.
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(DOCS / "_ext"))
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
# The site shows the notebooks' full runs unless the builder asks for the short ones; the
# kernels inherit this process's environment.
os.environ.setdefault("CASVOICE_FAST", "0")
# ipykernel draws figures inline only when MPLBACKEND is unset: a builder's MPLBACKEND=Agg
# would leave the notebook pages without their figures.
os.environ.pop("MPLBACKEND", None)

import casvoice  # noqa: E402

project = "casvoice"
author = "casvoice developers"
copyright = "casvoice developers, MIT licence"
version = release = casvoice.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_nb",
    "casvoice_docs",
]

root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
templates_path = ["_templates"]

# The site's table of contents, appended to the front page at build time so that
# docs/index.md stays plain Markdown on GitHub (tests/test_docs_site.py checks that every page
# is here). (caption, [document, ...]) in the sidebar's order.
casvoice_toctree = [
    ("Start here", ["getting-started", "walkthrough-recording", "glossary", "capabilities"]),
    ("Notebooks", ["notebooks/README", "notebooks/01_glottis", "notebooks/02_vocal_tract",
                   "notebooks/03_coupled", "notebooks/04_straight_tube", "notebooks/05_pulse_fit",
                   "notebooks/06_recording_fit", "notebooks/07_regime_maps"]),
    ("Results", ["report", "glottis", "tract", "coupled", "straight-tubes", "continuation",
                 "maps", "recordings", "egg-scores", "fitting", "leaky-glottis", "speed"]),
    ("Reference", ["api", "model-spec"]),
    ("Development", ["architecture", "testing", "dependencies", "status"]),
]

# --- MyST and the notebooks -------------------------------------------------------------
# anchors for headings, as GitHub makes them, so page.md#heading links work on both
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
# Run every notebook at every build: stored outputs are never what the site shows.
nb_execution_mode = "force"
nb_execution_timeout = 900  # s per cell; the longest full-run cell (straight tubes) is ~3 min
nb_execution_raise_on_error = True  # a cell error fails the build, with its traceback
nb_execution_show_tb = True
nb_merge_streams = True

# --- the API reference ------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
# numpydoc renders Parameters/Returns (with their units); the class pages list their members
# through autodoc, so numpydoc's own member tables would be a second copy.
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# --- HTML -------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"casvoice {release}"
html_static_path = []
html_extra_path = []  # casvoice_docs adds the report's folder when it has built it
html_show_sourcelink = False

# --- the report -------------------------------------------------------------------------
from casvoice_docs import report_mode  # noqa: E402

rst_epilog = {
    "full": ".. |report_command| replace:: ``casvoice report`` (the full run)",
    "quick": ".. |report_command| replace:: ``casvoice report --quick`` (the short run)",
    "skip": ".. |report_command| replace:: nothing: this build skipped it "
            "(``CASVOICE_DOCS_REPORT=skip``), and the page below says so",
}[report_mode()]
