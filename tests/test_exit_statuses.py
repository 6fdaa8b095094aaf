"""One table of exit statuses: in every command's --help and in the README, the same."""

import re
from pathlib import Path

from casvoice.cli import EXIT_STATUSES, build_parser

README = Path(__file__).resolve().parents[1] / "README.md"


def test_every_help_ends_with_the_exit_statuses():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.choices and "simulate" in a.choices)
    assert len(sub.choices) >= 10
    for name, command in [("casvoice", parser), *sub.choices.items()]:
        text = " ".join(command.format_help().split())
        for code, meaning in EXIT_STATUSES:
            assert f"{code} {' '.join(meaning.split())}" in text, (name, code)


def test_the_readme_has_the_same_table():
    rows = re.findall(r"^\| (\d+) \| (.+) \|$", README.read_text(encoding="utf-8"), re.M)
    assert [(int(c), m) for c, m in rows] == list(EXIT_STATUSES)
