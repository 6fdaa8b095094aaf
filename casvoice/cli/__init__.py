"""``casvoice`` command line: one subcommand module per area, registered here.

Every subcommand module exposes ``register(subparsers)``; a handler takes the parsed
arguments and returns an exit status from :data:`EXIT_STATUSES` (printed in every
``--help``, after the command's outputs: :mod:`.outputs_help`). A
:class:`casvoice.errors.CasvoiceError` (bad input, no solution, diverging run) prints one line
to stderr and exits with status 2; Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import textwrap

from ..errors import CasvoiceError
from . import outputs_help

#: The exit statuses of every command (the README has the same table).
EXIT_STATUSES = (
    (0, "done"),
    (2, "bad input or usage: one line on stderr names the quantity and the fix; nothing "
        "written"),
    (3, "finished with a result to look at: a check failed, a fit did not succeed, a "
        "continuation stopped before its end, some sweep points or report sections failed; "
        "the results are printed and kept, and a line on stderr says what to look at"),
    (130, "interrupted (Ctrl-C): finished work kept (sweep and branch files resume)"),
    (1, "internal error (a bug): a traceback; please report it"),
)
EXIT_EPILOG = "exit status:\n" + "\n".join(
    textwrap.fill(text, 78, initial_indent=f"  {code:>3}  ", subsequent_indent=" " * 7)
    for code, text in EXIT_STATUSES)


class _Formatter(argparse.HelpFormatter):
    """argparse's formatter, but the exit-status table keeps its lines and the outputs
    section is laid out by :func:`outputs_help.layout`; each section of an epilog (they are
    separated by blank lines) on its own."""

    def _fill_text(self, text, width, indent):
        parts = []
        for part in text.split("\n\n"):
            if part.startswith("exit status:"):
                parts.append("".join(indent + line for line in part.splitlines(keepends=True)))
            elif part.startswith(outputs_help.HEADING):
                parts.append(outputs_help.layout(part, width, indent))
            else:
                parts.append(super()._fill_text(part, width, indent))
        return "\n\n".join(parts)


# Subcommand modules, in the order their commands appear in --help.
_MODULES = ("glottis", "inverse", "tract", "pulses", "fit", "sweep", "map", "orbit", "continue_",
            "report", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="casvoice",
        description="Physical glottis + vocal-tract models (Aalto 2009) on CasADi.",
        epilog=EXIT_EPILOG,
        formatter_class=_Formatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _MODULES:
        try:
            mod = importlib.import_module(f"casvoice.cli.{name}")
        except ModuleNotFoundError as exc:  # an area not built yet
            if exc.name == f"casvoice.cli.{name}":
                continue
            raise
        mod.register(sub)
    for name, command in sub.choices.items():
        # what the command prints and writes, then one table of exit statuses, in every --help
        if EXIT_EPILOG in (command.epilog or ""):
            continue  # an alias of a command already done
        sections = [command.epilog.rstrip()] if command.epilog else []
        sections += [outputs_help.epilog(name) or "", EXIT_EPILOG]
        command.epilog = "\n\n".join(s for s in sections if s)
        if command.formatter_class is argparse.HelpFormatter:
            command.formatter_class = _Formatter
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except CasvoiceError as exc:
        print(f"casvoice {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"casvoice {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`casvoice ... | head`): no traceback; silence the final flush
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
