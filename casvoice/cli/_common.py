"""Helpers shared by the subcommand modules: JSON output, KEY=VALUE parsing, lazy parser
pieces and the output files of a command.

Start-up: building the parser must stay cheap (no matplotlib, scipy.signal, scipy.optimize,
experiments), so whatever needs a heavy import to be *listed* (the tube sets, the coupled
presets) is filled in only when help is printed (:func:`defer_help`) or an argument checked
(:class:`LazyChoices`).

Output files (:class:`Outputs`): every path is checked before any work (known extension,
a folder that exists or can be created, and really is writable: ``os.access`` and a probe
file, since ``os.access`` says yes to root everywhere; not a symbolic link; not one of the
command's inputs, by name, after resolving links, or as the same file through a hard
link); the files are rendered to temporaries beside their targets and renamed into place
together at the end, so a failed or interrupted command writes none of them.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from ..atomic import file_mode
from ..errors import ParameterError

#: Figure formats (matplotlib writes all three with its default backend).
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def strict_json(value):
    """``value`` with every non-finite float (NaN, ±inf, NumPy's too) replaced by None, so
    that it serialises as standard JSON (RFC 8259 has no NaN or Infinity: jq, JavaScript and
    most JSON readers other than Python's refuse them). Containers are copied; arrays become
    lists."""
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict_json(value.tolist())
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if np.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def emit(result: dict, as_json: bool, text: str | None = None) -> None:
    """Print ``result`` as one JSON object (``--json``) or as the human-readable ``text``.
    The JSON is standard: a quantity that is not a finite number (a pure translation's node,
    an undefined ratio) is ``null``."""
    if as_json:
        json.dump(strict_json(result), sys.stdout, default=_default, allow_nan=False)
        sys.stdout.write("\n")
    else:
        if text is None:
            text = "\n".join(f"{k}: {v}" for k, v in result.items())
        print(text)


def audio_fields(path, audio) -> dict:
    """The JSON fields that say which part of which recording a command read: ``file``,
    ``channel`` (int or "mean"), ``start_s``, ``end_s`` (s, in the file) and ``fs_hz``."""
    return {
        "file": str(path),
        "channel": audio.channel,
        "start_s": audio.start,
        "end_s": audio.start + audio.duration,
        "fs_hz": audio.rate,
    }


def parse_assignments(items: list[str] | None) -> dict[str, float]:
    """``["k11=100", "g=2e-4"]`` → ``{"k11": 100.0, "g": 2e-4}`` with clear errors."""
    out: dict[str, float] = {}
    for item in items or []:
        if "=" not in item:
            raise ParameterError(f"--set expects PARAM=VALUE, got {item!r}")
        key, _, val = item.partition("=")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            raise ParameterError(f"--set {key}: {val!r} is not a number") from None
    return out


# --- the straight-tube case and the parameters: --case, --set, --assign -----------------


def tube_cases() -> list[str]:
    """The straight-tube cases (``--case``), loaded on first use (the experiment is heavy)."""
    from ..experiments.straight_tube import TUBE_SETS

    return sorted(TUBE_SETS)


def add_case_options(p, case_help: str, set_help: str, *, assign: bool = False) -> None:
    """``--case CASE`` (a straight-tube case, :func:`tube_cases`), ``--set PARAM=VALUE``
    (repeatable) and, with ``assign``, the old ``--assign PARAM=VALUE``; read them with
    :func:`case_and_assignments`."""
    case = p.add_argument("--case", default=None, metavar="CASE", help=case_help)
    case.choices = LazyChoices(tube_cases)
    p.add_argument("--set", action="append", default=None, metavar="PARAM=VALUE",
                   help=set_help)
    if assign:
        p.add_argument("--assign", action="append", default=None, metavar="PARAM=VALUE",
                       help="the old spelling of --set PARAM=VALUE (accepted in this release "
                       "only, with a note)")


def case_and_assignments(args) -> tuple[str | None, dict[str, float]]:
    """``(case, assignments)`` from the options of :func:`add_case_options`.

    The old spellings (``--set set1`` for ``--case set1``, ``--assign`` for ``--set``) are
    taken for one release, each with a note on stderr. Raises :class:`ParameterError` for an
    item of ``--set`` that is neither PARAM=VALUE nor a case, or for two cases.
    """
    case, items = args.case, []
    if getattr(args, "assign", None):
        _note(args, "--assign is now --set PARAM=VALUE (the old spelling is accepted in this "
              "release only)")
        items += args.assign  # before --set's: the new spelling wins
    for item in args.set or []:
        if "=" in item:
            items.append(item)
            continue
        if item not in tube_cases():
            raise ParameterError(
                f"--set expects PARAM=VALUE (a glottis parameter), got {item!r}; a "
                f"straight-tube case is --case ({', '.join(tube_cases())})")
        _note(args, f"--set {item} names the straight-tube case, which is now --case {item} "
              "(the old spelling is accepted in this release only)")
        if case is not None and case != item:
            raise ParameterError(f"--case {case} and --set {item} name two straight-tube "
                                 "cases: give one, as --case")
        case = item
    return case, parse_assignments(items)


def _note(args, text: str) -> None:
    print(f"casvoice {args.command}: note: {text}", file=sys.stderr)


# --- lazy parser pieces ---------------------------------------------------------------


class LazyChoices:
    """``choices`` of an argument computed on first use (a membership test or help).

    Assign it to the action *after* ``add_argument`` (``action.choices = LazyChoices(f)``):
    ``add_argument`` itself formats the choices, which would load them at once.
    """

    def __init__(self, load: Callable[[], Iterable]):
        self._load = load
        self._items: tuple | None = None

    def _get(self) -> tuple:
        if self._items is None:
            self._items = tuple(self._load())
        return self._items

    def __contains__(self, value) -> bool:
        return value in self._get()

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())


def defer_help(parser, fill: Callable[[object], None]) -> None:
    """Run ``fill(parser)`` just before ``parser``'s help is first formatted.

    For descriptions and help strings that need a heavy import to be written (``--help`` of
    that one subcommand pays for it; building the parser does not).
    """
    original = parser.format_help
    pending = [fill]

    def format_help():
        while pending:
            pending.pop()(parser)
        return original()

    parser.format_help = format_help


# --- output files -----------------------------------------------------------------------


def _or(suffixes) -> str:
    items = list(suffixes)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def _same_file(a: Path, b: Path) -> bool:
    """``a`` and ``b`` name one file: the same path once links are resolved, or, when both
    exist, the same inode on the same device (a hard link has no other trace)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:  # one of them does not exist (yet): no file to share
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def check_output_path(
    path: Path, option: str, suffixes: Iterable[str], *, inputs: Iterable = ()
) -> Path:
    """Raise :class:`ParameterError` unless a ``suffixes`` file can be written at ``path``.

    The folder must exist, or its nearest existing ancestor must be a folder in which files
    can be created (probed: ``os.access`` alone says yes to root on /proc and the like).
    ``path`` must not be a symbolic link (one planted in a shared folder would redirect the
    write to wherever it points), nor one of ``inputs`` (pairs ``(path, name)``, ``name``
    the option or argument that gave it): writing there would destroy what the command
    reads. Nothing is left behind.
    """
    path = Path(path)
    suffixes = tuple(suffixes)
    if path.suffix.lower() not in suffixes:
        raise ParameterError(f"{option} must name a {_or(suffixes)} file, got {path}")
    if os.path.islink(path):
        raise ParameterError(
            f"{option} {path} is a symbolic link (to {os.readlink(path)}): refused, since a "
            "link planted in a shared folder would redirect the write; remove it or name "
            "another file"
        )
    if path.is_dir():
        raise ParameterError(f"{option} {path} is a folder, not a {_or(suffixes)} file")
    for source, name in inputs:
        if _same_file(path, Path(source)):
            how = "" if os.path.abspath(path) == os.path.abspath(source) else " (through a link)"
            raise ParameterError(
                f"{option} {path} is the input {name} {source}{how}: writing it would "
                "destroy what the command reads; name another file"
            )
    folder = Path(os.path.abspath(path)).parent
    while not os.path.lexists(folder):
        folder = folder.parent
    if not folder.is_dir():
        raise ParameterError(f"{option} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ParameterError(f"{option} {path}: the folder {folder} is not writable")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".casvoice-probe-")
    except OSError as exc:
        raise ParameterError(
            f"{option} {path}: cannot create files in {folder} ({exc.strerror})"
        ) from None
    os.close(fd)
    os.unlink(probe)
    return path


class Outputs:
    """The output files of one command, checked before the work and written all or none.

    ::

        outputs = Outputs()
        outputs.add(args.plot, "--plot", PLOT_SUFFIXES)  # checked now: ParameterError
        with outputs:                                    # renamed into place on success
            result = work()
            if args.plot is not None:
                outputs.write(args.plot, lambda tmp: save_figure(make_figure(result), tmp))

    ``write`` renders a file into a temporary beside its target (same suffix, so writers
    that check it are content); leaving the ``with`` block normally renames them all into
    place (each rename atomic); an exception (or Ctrl-C) deletes them, and any folder
    created for them, and propagates.

    The command's input files are protected: ``Outputs(inputs=[(args.file, "FILE.wav")])``
    or :meth:`protect`; an output that is one of them is refused (:func:`check_output_path`).
    """

    def __init__(self, inputs: Iterable = ()):
        self._targets: dict[str, str] = {}
        self._pending: list[tuple[str, Path]] = []
        self._made: list[Path] = []
        self._inputs: list[tuple[Path, str]] = []
        for source, name in inputs:
            self.protect(source, name)

    def protect(self, path, option: str) -> None:
        """Refuse ``path``, an input of the command given by ``option``, as an output: now
        for the outputs already added, later in :meth:`add` (``None``: no input)."""
        if path is None:
            return
        path = Path(path)
        for key, name in self._targets.items():
            if _same_file(Path(key), path):
                raise ParameterError(
                    f"{name} {key} is the input {option} {path}: writing it would destroy "
                    "what the command reads; name another file"
                )
        self._inputs.append((path, option))

    def add(self, path, option: str, suffixes: Iterable[str]) -> Path | None:
        """Check the output ``path`` of ``option`` (``None``: not requested) now."""
        if path is None:
            return None
        path = check_output_path(Path(path), option, suffixes, inputs=self._inputs)
        key = os.path.abspath(path)
        if key in self._targets:
            raise ParameterError(f"{self._targets[key]} and {option} both name {path}")
        self._targets[key] = option
        return path

    def write(self, path, writer: Callable[[str], object]) -> Path:
        """Render ``path`` with ``writer(temporary_path)``; it appears when the block ends."""
        path = Path(path)
        self._mkdirs(path.parent)
        fd, tmp = tempfile.mkstemp(
            dir=path.parent or ".", prefix=f".{path.name}.", suffix=".part" + path.suffix
        )
        os.close(fd)
        self._pending.append((tmp, path))
        os.chmod(tmp, file_mode())  # what a plain open() would give
        writer(tmp)
        return path

    def _mkdirs(self, folder: Path) -> None:
        missing = []
        while not os.path.lexists(folder):
            missing.append(folder)
            folder = folder.parent
        for d in reversed(missing):
            d.mkdir()
            self._made.append(d)

    def commit(self) -> None:
        """Rename every rendered file into place."""
        try:
            while self._pending:
                tmp, path = self._pending[0]
                try:
                    os.replace(tmp, path)
                except OSError as exc:
                    raise ParameterError(f"cannot write {path}: {exc.strerror}") from None
                self._pending.pop(0)
            self._made.clear()
        finally:
            self.discard()

    def discard(self) -> None:
        """Delete the rendered files not yet in place, and the folders made for them."""
        for tmp, _ in self._pending:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        self._pending.clear()
        for d in reversed(self._made):
            try:
                d.rmdir()
            except OSError:
                pass
        self._made.clear()

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def save_figure(fig, path, format: str | None = None, dpi: float = 110) -> None:
    """Save ``fig`` to ``path`` (format from ``format`` or the suffix) and close it."""
    fmt = format or Path(path).suffix.lstrip(".").lower() or "png"
    try:
        fig.savefig(path, dpi=dpi, format=fmt)
    finally:
        if "matplotlib.pyplot" in sys.modules:
            sys.modules["matplotlib.pyplot"].close(fig)
