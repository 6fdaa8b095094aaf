"""Start-up: building the command line, and the light commands, load no heavy module.

Checked on ``sys.modules`` in a fresh interpreter (deterministic; no wall times here —
``casvoice bench`` reports those).
"""

import json
import subprocess
import sys

import pytest

HEAVY = (
    "matplotlib",
    "scipy.signal",
    "scipy.optimize",
    "casvoice.experiments",
    "casvoice.coupled_model",
    "casvoice.plots",
)


def _loaded_after(code: str) -> list[str]:
    script = (
        "import sys, json\n"
        f"{code}\n"
        f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_building_the_parser_imports_nothing_heavy():
    assert _loaded_after("from casvoice.cli import build_parser; build_parser()") == []


def test_import_casvoice_is_light():
    code = "import casvoice\nassert 'casvoice.engines' not in sys.modules, 'engines loaded'"
    assert _loaded_after(code) == []


@pytest.mark.parametrize(
    "argv",
    [["stiffness", "--f1", "100", "--f2", "105", "--json"], ["presets", "--show", "glottis"]],
)
def test_light_commands_stay_light(argv):
    code = (
        "import contextlib, io\n"
        "from casvoice.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        f"    assert main({argv!r}) == 0\n"
    )
    assert _loaded_after(code) == []


def test_help_still_lists_what_is_loaded_lazily(capsys):
    from casvoice.cli import build_parser

    parser = build_parser()
    for argv, words in (
        (["simulate", "--help"], ["feedforward", "feedback", "glottis-asym", "accurate"]),
        (["sweep", "--help"], ["set1", "set2", "Sets:"]),
    ):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        assert exc.value.code == 0
        out = capsys.readouterr().out
        for w in words:
            assert w in out, (argv, w)


def test_lazy_choices_still_reject_unknown_values(capsys):
    from casvoice.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--scheme", "euler"])
    assert exc.value.code == 2 and "invalid choice: 'euler'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", "--case", "set9"])
    assert "'set1'" in capsys.readouterr().err


def test_every_public_name_resolves():
    import casvoice

    for name in casvoice.__all__:
        assert getattr(casvoice, name) is not None, name
    assert set(casvoice.__all__) <= set(dir(casvoice))
    with pytest.raises(AttributeError):
        casvoice.no_such_name  # noqa: B018
