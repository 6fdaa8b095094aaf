"""Append-only JSON Lines stores that survive a kill and refuse a second writer: the files
of sweeps (:class:`casvoice.sweeps.SweepStore`) and of continued branches
(:class:`casvoice.continuation.branch_store.BranchStore`).

A store is a header line ``{"format": FORMAT, "meta": {...}}`` naming what the file holds
(a sweep's task and settings, a branch's problem), then one JSON record per line, each
appended with one ``write`` and flushed to disk before the next. What this buys, and why:

* **Nothing finished is lost.** The file is opened with ``O_APPEND`` and never with
  ``O_TRUNC``; a write that fails midway is cut back off, so the next record never joins a
  partial line; a last line cut short by a kill is dropped (with a warning) by truncating the
  file in place to the end of its last complete line, never by rewriting it (rewriting once
  left a 147 MB store empty after a SIGKILL mid-rewrite). Any other malformed line is an
  error naming the line, and the file is left as it is.
* **Another file is never taken over.** A file whose header names another format (another
  kind of store, or a file that is no store) or other ``meta`` (another problem) is refused
  with :class:`~casvoice.errors.DataFileError`, untouched. A one-line file that is not the
  start of this store's header is refused, not "repaired" to nothing.
* **One writer.** Opening takes an exclusive advisory lock (``flock``) held until
  :meth:`JsonLinesStore.close` or the end of a ``with`` block: a second store on the same
  file, in this process or another, raises :class:`~casvoice.errors.StoreLockedError` at
  once (naming the holder's pid on Linux). The lock also covers the repair, which must not
  cut the line another writer is writing. Where ``fcntl`` is missing (Windows), or the file
  system refuses ``flock`` (a warning says so), the file is not locked.
* **No redirection.** A path that is a symbolic link is refused (``O_NOFOLLOW``): a link
  planted in a shared folder would otherwise let one user's run append to, or repair, any
  file the link points to.

Subclasses set :attr:`FORMAT` and :attr:`KIND` (the word used in messages) and parse their
records in :meth:`JsonLinesStore._load`.
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
from pathlib import Path

from .errors import DataFileError, StoreLockedError

try:
    import fcntl
except ImportError:  # Windows: no advisory locks; the store is then not locked (documented)
    fcntl = None

_O_BINARY = getattr(os, "O_BINARY", 0)  # Windows: no newline translation on os.write
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


class JsonLinesStore:
    """A locked, append-only JSON Lines file of records after a header line (module text).

    ``path`` is created (with its folder) if missing; ``meta`` is what the header must name.
    ``replace=True`` starts the file afresh: its records are dropped, under the lock, once
    the header has been checked to be this kind of store (any problem), so that only a file
    of this kind is ever emptied.
    """

    FORMAT = "casvoice-store/1"
    KIND = "store"

    def __init__(self, path, meta: dict, *, replace: bool = False):
        self.path = Path(path)
        self.meta = json.loads(json.dumps(meta))  # as it will read back
        self._fd: int | None = None
        if os.path.islink(self.path):
            raise DataFileError(
                f"{self.path} is a symbolic link: a {self.KIND} file is written only where "
                "it is named (pass the real path)"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        created = not self.path.exists()
        # O_APPEND: every write lands at the end, whatever the file offset; no O_TRUNC ever.
        flags = os.O_RDWR | os.O_CREAT | os.O_APPEND | _O_BINARY | _O_NOFOLLOW
        try:
            fd = os.open(self.path, flags, 0o666)
        except OSError as exc:
            raise DataFileError(
                f"{self.path}: cannot open the {self.KIND} file ({exc.strerror})"
            ) from None
        try:
            _lock(fd, self.path, self.KIND)  # before reading: the repair must be ours alone
            self._fd = fd
            if replace:
                self._check_kind()
                self._truncate_to(0)
            self._read()
            if os.fstat(fd).st_size == 0:  # new, or a cut header
                self._write_line(self._header())
            if created:
                _fsync_dir(self.path.parent)  # the new name survives a crash too
        except BaseException:
            self._fd = None
            os.close(fd)
            raise

    # --- what a subclass supplies ---------------------------------------------------------

    def _load(self, line_no: int, rec) -> None:
        """Take the record ``rec`` read from line ``line_no`` (1-based) of the file."""
        raise NotImplementedError

    # --- the file -------------------------------------------------------------------------

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        self.close()

    def fileno(self) -> int | None:
        """The locked descriptor of the open file (None once closed)."""
        return self._fd

    def close(self) -> None:
        """Release the file and its lock (closing the descriptor drops the ``flock``)."""
        fd, self._fd = getattr(self, "_fd", None), None
        if fd is not None:
            os.close(fd)

    def _header(self) -> dict:
        return {"format": self.FORMAT, "meta": self.meta}

    def _contents(self) -> bytes:
        with open(self._fd, "rb", closefd=False) as f:  # the locked file, not the name
            f.seek(0)
            return f.read()

    def _not_ours(self) -> DataFileError:
        return DataFileError(
            f"{self.path}: not a casvoice {self.KIND} file (its first line has no "
            f'"format": "{self.FORMAT}"); pass another file'
        )

    def _check_kind(self) -> None:
        """Refuse (untouched) a non-empty file whose first line is not this kind's header."""
        data = self._contents()
        if not data:
            return
        first = data.split(b"\n", 1)[0]
        try:
            rec = json.loads(first)
        except ValueError:
            rec = None
        if not (isinstance(rec, dict) and rec.get("format") == self.FORMAT):
            raise self._not_ours()

    def _read(self) -> None:
        data = self._contents()
        if not data:
            return
        lines = data.split(b"\n")
        complete = lines[-1] == b""  # the file ends with a newline
        lines = lines[:-1] if complete else lines
        header = json.dumps(self._header(), allow_nan=True).encode()
        for i, line in enumerate(lines):
            try:
                rec = json.loads(line)
            except ValueError:  # JSONDecodeError, or bytes that are not UTF-8
                # Only the last line can be cut by an interrupted write. A cut first line is
                # repaired only if it is the start of this store's header: a one-line file
                # that is not a store is refused, not emptied.
                if i == len(lines) - 1 and not complete and (i > 0 or header.startswith(line)):
                    warnings.warn(
                        f"{self.path}: ignoring the cut-off last line {i + 1} (an "
                        "interrupted write); what it held is computed again",
                        RuntimeWarning,
                        stacklevel=4,
                    )
                    self._truncate_to(len(data) - len(line))
                    return
                raise DataFileError(
                    f"{self.path}: line {i + 1} is not JSON; the {self.KIND} file "
                    "is damaged (delete it or pass another file)"
                ) from None
            if i == 0:
                if not isinstance(rec, dict) or rec.get("format") != self.FORMAT:
                    raise self._not_ours()
                if rec.get("meta") != self.meta:
                    raise DataFileError(
                        f"{self.path} holds a different {self.KIND} ({rec.get('meta')}), not "
                        f"{self.meta}; pass another file, or delete it to start again"
                    )
                continue
            self._load(i + 1, rec)
        if not complete:
            # The last line is whole JSON but lost its newline (a write cut just before it):
            # keep the record, and end the line so the next record does not join it.
            self._append(b"\n")

    def _truncate_to(self, size: int) -> None:
        """Cut the file in place to ``size`` bytes (the end of its last complete line):
        ``ftruncate`` only drops the tail, so a kill at any moment leaves either the old
        file or the repaired one, and every complete line stays where it is."""
        os.ftruncate(self._fd, size)
        os.fsync(self._fd)

    def _append(self, data: bytes) -> None:
        end = os.fstat(self._fd).st_size
        try:
            view = memoryview(data)
            while view:  # os.write may write less than asked (signals, full disk)
                view = view[os.write(self._fd, view) :]
            os.fsync(self._fd)
        except BaseException:
            # A half-written line would be glued to the next record; drop it (only it: the
            # file is locked, so everything before ``end`` is ours and complete).
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, end)
            raise

    def _write_line(self, obj: dict) -> None:
        self._append((json.dumps(obj, allow_nan=True) + "\n").encode())


def _lock(fd: int, path: Path, kind: str) -> None:
    """Take the file's exclusive lock, or raise :class:`StoreLockedError` at once."""
    if fcntl is None:
        return
    try:
        # flock, not fcntl/lockf: a POSIX lock would be dropped when any descriptor of the
        # file in this process is closed; flock belongs to this open file only.
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = _lock_holder(fd)
        who = f"another {kind} (pid {pid})" if pid is not None else f"another {kind}"
        raise StoreLockedError(
            f"{path} is locked: {who} is writing it. Wait for that {kind} to finish, or "
            "pass another file",
            path=str(path),
            pid=pid,
        ) from None
    except OSError as exc:  # e.g. a network or FUSE file system without flock
        warnings.warn(
            f"{path}: cannot lock the {kind} file ({exc}); running unlocked, so do not start "
            f"a second {kind} on it",
            RuntimeWarning,
            stacklevel=4,
        )


def _lock_holder(fd: int) -> int | None:
    """The pid holding the ``flock`` of ``fd``'s file, from Linux's /proc/locks; else None."""
    try:
        st = os.fstat(fd)
        ident = (os.major(st.st_dev), os.minor(st.st_dev), st.st_ino)
        with open("/proc/locks") as f:
            for line in f:
                # "1: FLOCK  ADVISORY  WRITE 5083 fe:00:2147495 0 EOF" ("->" marks waiters)
                fields = line.split()
                if len(fields) < 6 or fields[1] != "FLOCK":
                    continue
                maj, mnr, ino = fields[5].split(":")
                if (int(maj, 16), int(mnr, 16), int(ino)) == ident and int(fields[4]) > 0:
                    return int(fields[4])
    except (OSError, ValueError, AttributeError):
        pass
    return None


def _fsync_dir(path: Path) -> None:
    if os.name != "posix":
        return
    with contextlib.suppress(OSError):
        dfd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
