"""``casvoice`` command line: one subcommand module per area, registered here.

Every subcommand module exposes ``register(subparsers)``; a handler takes the parsed
arguments and returns an exit status. A :class:`casvoice.errors.CasvoiceError` (bad input,
no solution, diverging run) prints one line to stderr and exits with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import CasvoiceError

# Subcommand modules, in the order their commands appear in --help.
_MODULES = ("glottis", "inverse", "tract", "pulses", "fit", "sweep", "orbit", "continue_", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="casvoice",
        description="Physical glottis + vocal-tract models (Aalto 2009) on CasADi.",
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
