"""The public API: one ``simulate`` (its deprecated aliases warn and give the same run), the
public names of what the README and the notebooks use, and the progress display, which is
the caller's (none by default; the command line passes one)."""

import ast
import importlib
import importlib.util
import inspect
import itertools
import json
import re
import sys
import warnings
from dataclasses import fields
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import casvoice
import casvoice.engines
import casvoice.engines.coupled
import casvoice.engines.run
import casvoice.progress
from casvoice.cli import main
from casvoice.engines import RunOptions, simulate
from casvoice.errors import ParameterError
from casvoice.parameters import GlottisParameters

ROOT = Path(__file__).resolve().parents[1]


def _same_run(a, b):
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.mode, b.mode)


def test_simulate_glottis_is_a_deprecated_alias_of_simulate():
    new = simulate("glottis-asym", 0.05, 2e-5, "accurate")
    for old in (casvoice.simulate_glottis, casvoice.engines.simulate_glottis,
                casvoice.engines.run.simulate_glottis):
        with pytest.warns(DeprecationWarning, match=r"simulate_glottis .*casvoice\.simulate") as rec:
            sim = old("glottis-asym", 0.05, 2e-5, "accurate")  # the old positional order
        # the warning points at the caller's line
        assert [w.filename for w in rec if w.category is DeprecationWarning] == [__file__]
        _same_run(sim, new)
    # as before, the glottis alias refuses a coupled model
    with pytest.warns(DeprecationWarning), pytest.raises(ParameterError, match="simulate_glottis"):
        casvoice.simulate_glottis("feedback", duration=0.01)


def test_simulate_coupled_is_a_deprecated_alias_of_simulate():
    new = simulate("feedback", duration=0.02, every=3)
    for old in (casvoice.simulate_coupled, casvoice.engines.simulate_coupled,
                casvoice.engines.coupled.simulate_coupled):
        with pytest.warns(DeprecationWarning, match=r"simulate_coupled .*casvoice\.simulate") as rec:
            sim = old("feedback", duration=0.02, every=3)
        assert [w.filename for w in rec if w.category is DeprecationWarning] == [__file__]
        _same_run(sim, new)
        np.testing.assert_array_equal(sim.p_mouth, new.p_mouth)
    # as before, the coupled alias refuses the glottis alone
    with pytest.warns(DeprecationWarning), pytest.raises(ParameterError, match="CoupledModel"):
        casvoice.simulate_coupled(GlottisParameters(), duration=0.01)


def test_the_deprecated_aliases_are_not_advertised():
    assert "simulate_glottis" not in casvoice.__all__
    assert "simulate_coupled" not in casvoice.__all__
    assert "simulate_glottis" not in casvoice.engines.__all__


def test_the_options_are_declared_once_and_unknown_ones_named():
    """help(simulate) lists every option of RunOptions, with its default; a misspelt one is
    a TypeError naming the function and the options, as for any Python function."""
    options = {f.name: f.default for f in fields(RunOptions)}
    for f in (simulate, casvoice.engines.run.simulate_glottis,
              casvoice.engines.coupled.simulate_coupled):
        sig = inspect.signature(f).parameters
        shown = {n: p.default for n, p in sig.items() if p.kind is p.KEYWORD_ONLY}
        assert shown == options, f.__name__
    assert inspect.signature(simulate).parameters["dt"].default == 2e-5
    with pytest.raises(TypeError, match=r"simulate\(\) got an unexpected keyword argument "
                                        r"'evry'.*every"):
        simulate("glottis", duration=0.01, evry=2)


# --- public names -----------------------------------------------------------------------

# the public name → the object's home (the deep path the README or a notebook used)
PUBLIC = {
    "casvoice.continue_level_orbits": "casvoice.continuation.level_section.continue_level_orbits",
    "casvoice.continue_orbit": "casvoice.continuation.orbits.continue_orbit",
    "casvoice.coupled_orbit": "casvoice.continuation.coupled_orbits.coupled_orbit",
    "casvoice.continue_tube_orbits": "casvoice.experiments.straight_tube.continue_tube_orbits",
    "casvoice.fit_glottis": "casvoice.inverse.glottis_fit.fit_glottis",
    "casvoice.fit_recording": "casvoice.inverse.recording_fit.fit_recording",
    "casvoice.plot_recording_fit": "casvoice.inverse.fit_plots.plot_recording_fit",
    "casvoice.fit_area_function": "casvoice.inverse.area_fit.fit_area_function",
    "casvoice.plot_geometry": "casvoice.tract.tract_plots.plot_geometry",
    "casvoice.plot_pressure_modes": "casvoice.tract.tract_plots.plot_pressure_modes",
    "casvoice.plot_formant_table": "casvoice.tract.tract_plots.plot_formant_table",
    "casvoice.ProgressBar": "casvoice.progress.ProgressBar",
    "casvoice.tract.resistive": "casvoice.tract.resonances.resistive",
    "casvoice.tract.energy": "casvoice.tract.fem.energy",
    "casvoice.tract.load": "casvoice.tract.geometry.load",
    "casvoice.experiments.lengths_for": "casvoice.experiments.straight_tube.lengths_for",
    "casvoice.inverse.reference_lf_target": "casvoice.inverse.pulsefit.reference_lf_target",
    "casvoice.engines.STEP_OUTPUTS": "casvoice.engines.scheme.STEP_OUTPUTS",
}


def _resolve(path: str):
    module, _, name = path.rpartition(".")
    return getattr(importlib.import_module(module), name)


def test_public_names_are_the_objects_at_their_old_paths_which_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a name that did not move keeps its path silently
        for public, home in PUBLIC.items():
            assert _resolve(public) is _resolve(home), public
    for public in PUBLIC:
        if public.count(".") == 1:
            assert public.split(".")[1] in casvoice.__all__, public


def _imports(code: str) -> list[str]:
    """Every casvoice path ``code`` imports: ``from a.b import c`` gives ``a.b`` and
    ``a.b.c``."""
    code = "\n".join(line for line in code.splitlines() if not line.lstrip().startswith("%"))
    paths = []
    for node in ast.walk(ast.parse(code)):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("casvoice"):
            paths += [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            paths += [a.name for a in node.names if a.name.startswith("casvoice")]
    return paths


def _deep(path: str) -> bool:
    """A module below a documented subpackage (not one of casvoice.analysis's, each a
    concept of its own), or a name imported from one."""
    parts = path.split(".")
    for k in range(len(parts), 2, -1):
        try:
            spec = importlib.util.find_spec(".".join(parts[:k]))
        except ModuleNotFoundError:  # a name inside a module, not a module
            spec = None
        if spec is not None:
            return parts[1] != "analysis" and (ROOT / "casvoice" / parts[1]).is_dir()
    return False


def test_readme_and_notebooks_import_public_paths_only():
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    sources = {"README.md": blocks[0]}
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        cells = json.loads(nb.read_text())["cells"]
        sources[nb.name] = "\n".join("".join(c["source"]) for c in cells
                                     if c["cell_type"] == "code")
    assert len(sources) >= 7
    deep = {name: [p for p in _imports(code) if _deep(p)] for name, code in sources.items()}
    assert deep == {name: [] for name in sources}
    assert _deep("casvoice.engines.coupled.simulate_coupled") and _deep("casvoice.tract.tract_plots")
    assert not _deep("casvoice.analysis.audio.read_audio") and not _deep("casvoice.tract.load")


# --- progress ---------------------------------------------------------------------------


class _Terminal:
    """``sys`` as casvoice.progress sees it: the stderr of the moment (capsys' during a
    test), said to be an interactive terminal."""

    @property
    def stderr(self):
        err = sys.stderr
        return SimpleNamespace(isatty=lambda: True, write=err.write, flush=err.flush)


@pytest.fixture
def terminal(monkeypatch):
    """stderr an interactive terminal, and a clock on which every reading is 10 s later:
    a bar that waits for a long run shows at once."""
    monkeypatch.setattr(casvoice.progress, "sys", _Terminal())
    clock = itertools.count(0.0, 10.0)
    monkeypatch.setattr(casvoice.progress, "time", SimpleNamespace(perf_counter=lambda: next(clock)))


def _bar(err: str, label: str) -> bool:
    return f"\r{label} [" in err and "100.0%" in err and err.endswith("\n")


def test_the_library_draws_no_progress_unless_asked(terminal, capsys):
    simulate("glottis", duration=0.1)
    simulate("glottis", duration=0.1, progress=False)
    assert capsys.readouterr().err == ""
    simulate("glottis", duration=0.1, progress=True)
    assert _bar(capsys.readouterr().err, "simulate[thesis]")
    simulate("feedback", duration=0.02, scheme="accurate", progress=casvoice.ProgressBar())
    assert _bar(capsys.readouterr().err, "coupled[accurate]")


def test_the_progress_bar_waits_for_a_terminal(capsys):
    simulate("glottis", duration=0.1, progress=casvoice.ProgressBar())
    assert capsys.readouterr().err == ""


def test_a_progress_callable_is_told_the_simulated_time_of_each_chunk():
    calls = []
    sim = simulate("glottis", duration=0.1, progress=lambda d, t: calls.append((d, t)))
    done, total = np.array(calls).T
    assert np.all(total == 0.1) and done[-1] == 0.1
    # a chunk is 2000 steps: the times reported before the last are the results' there
    steps = casvoice.engines.run.STEPS_INNER * casvoice.engines.run.N_OUTER
    np.testing.assert_array_equal(done[:-1], sim.t[steps : len(done) * steps : steps])
    assert len(done) == -(-(len(sim.t) - 1) // steps)  # the chunks the run's steps take


@pytest.mark.parametrize("bad", ["yes", 3, object()])
def test_a_bad_progress_is_named_before_the_run(bad):
    with pytest.raises(ParameterError, match="progress = .* must be None or False"):
        simulate("glottis", duration=0.1, progress=bad)


def test_the_command_line_shows_the_bar_as_before(terminal, capsys):
    assert main(["simulate", "--duration", "0.1", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["steps"] > 0 and _bar(err, "simulate[thesis]")
    assert main(["iaif", "--duration", "0.2", "--json"]) == 0
    assert _bar(capsys.readouterr().err, "coupled[thesis]")
