"""Turn a one-step function into a fast chunked simulator, compiled to C once and cached.

``unrolled_chunk(step, n_inner, n_outer)`` inlines ``n_inner`` step calls into one MX graph
and iterates it with ``mapaccum`` (a few hundred graph nodes per chunk, not one per step, so
build and compile times stay small). ``compile_function`` writes C
with CasADi's code generator, compiles it with the system C compiler (``cc``/``gcc``,
``-O3``) into a shared library named by the SHA-256 of the C source, flags and CPU, and loads
it with ``casadi.external``. A second run with the same model structure loads the cached
library without recompiling. Without a C compiler (or with ``CASVOICE_NO_COMPILE=1``) the
interpreted CasADi function is returned, with a warning.

Cache folder: ``$CASVOICE_CACHE`` or ``~/.cache/casvoice`` (created with mode 0700).

Every run loads native code from the cache, so nothing is loaded from it unchecked:

* trust: the folder, the library and its digest file must be owned by the current user and
  not writable by group or others (as ssh treats private keys); otherwise a warning names
  the path and the fix, and the library is compiled into a private folder of this process;
* integrity: each library ``NAME.so`` is published (atomically) with ``NAME.so.sha256``, the
  SHA-256 of its bytes (``sha256sum -c`` format); a library whose bytes do not match, or
  that has no digest file, is never loaded but rebuilt and republished, with a warning (a
  truncated library would otherwise kill the process with SIGBUS);
* faults: a cache path that is a file, a folder that cannot be created or written, or one
  deleted during the run, gives a warning and a private folder, never a traceback; the
  interpreted function is the last resort.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import shutil
import stat
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

# -fno-math-errno lets sqrt inline; no -ffast-math: NaN must survive to be detected.
# -march=native: ~9 % faster coupled steps (FMA, wider scheduling); the library is then tied
# to this CPU, so the CPU's identity is part of the cache key, and compilers that reject the
# flag get the portable set.
PORTABLE_CFLAGS = ("-O3", "-fno-math-errno", "-fPIC", "-shared")
CFLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fPIC", "-shared")


def cpu_tag() -> str:
    """A short identity of this CPU (model and feature flags) for the cache key."""
    import platform

    text = platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("model name", "flags", "Features")):
                    text += line
                if line.strip() == "":
                    break
    except OSError:
        text += platform.processor()
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def cache_dir() -> Path:
    """The cache folder, ``$CASVOICE_CACHE`` or ``~/.cache/casvoice``, created with mode 0700
    if missing (raises OSError if it cannot be; compile_function checks it before use)."""
    d = Path(os.environ.get("CASVOICE_CACHE", Path.home() / ".cache" / "casvoice"))
    d.mkdir(mode=0o700, parents=True, exist_ok=True)
    return d


def c_compiler() -> str | None:
    """The C compiler to use, or None (``$CC``, then cc, gcc, clang)."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def unrolled_chunk(
    step: ca.Function, n_inner: int, n_outer: int, name: str, snapshots: bool = False
) -> ca.Function:
    """``F(z0, *inputs) -> (z_end, Y[, Z])`` running ``n_inner * n_outer`` steps of an MX
    ``step(z, *inputs) -> (z, y)``.

    ``n_inner`` step calls are inlined into one MX graph (their SX pieces are called with
    the inputs by pointer, where ``mapaccum`` would copy them every step; inlining saves a
    call level), and that graph is iterated ``n_outer`` times by ``mapaccum``. ``Y`` has one
    column per step; ``Z`` (with ``snapshots``) the state after every inner chunk.
    """
    z = ca.MX.sym("z", step.size1_in(0))
    ins = [ca.MX.sym(f"in{k}", step.size1_in(k)) for k in range(1, step.n_in())]
    zz, ys = z, []
    for _ in range(n_inner):
        zz, y = step.call([zz, *ins], True, False)  # always_inline
        ys.append(y)
    inner = ca.Function(f"{name}_inner", [z, *ins], [zz, ca.horzcat(*ys)])
    acc = inner.mapaccum(f"{name}_acc", n_outer)
    Z, Y = acc(z, *[ca.repmat(a, 1, n_outer) for a in ins])
    outs = [Z[:, -1], Y, Z] if snapshots else [Z[:, -1], Y]
    return ca.Function(name, [z, *ins], outs)


# One phrase for every fallback to the interpreted engine. Measured with `casvoice bench`
# (glottis alone, dt = 2e-5 s): thesis 0.335 vs 6.17 us/step (18x), accurate 0.317 vs 7.30
# (23x, the table of docs/speed.md); `casvoice bench --quick` on a 2-core Xeon: 20x and 14x.
SLOWER = "roughly 10-25x slower (measured: casvoice bench)"

# Warnings already given in this process (a sweep calls compile_function many times).
_WARNED: set[str] = set()
# Per-process fallback folders, keyed by pid: a forked worker makes its own.
_PRIVATE: dict[int, Path] = {}


def _warn_once(key: str, message: str) -> None:
    """Warn (RuntimeWarning, pointing at the caller of compile_function) once per key."""
    if key in _WARNED:
        return
    _WARNED.add(key)
    warnings.warn(message, RuntimeWarning, stacklevel=3)


def _untrusted(st: os.stat_result) -> str | None:
    """Why a file or folder with status ``st`` must not be trusted with native code, or None.

    It must be owned by the current user and not writable by group or others: anyone who
    can write it can make every later run execute their code. POSIX only (on Windows the
    mode bits say nothing about other users).
    """
    if os.name != "posix":
        return None
    if st.st_uid != os.geteuid():
        return f"is owned by uid {st.st_uid}, not by you (uid {os.geteuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by group/others (mode {stat.S_IMODE(st.st_mode):03o})"
    return None


def _fix(path: Path) -> str:
    return (
        f"native code must be writable only by you: run `chmod go-w {path}` (and check its "
        "owner), or set CASVOICE_CACHE to a private folder"
    )


def _shared_cache() -> tuple[Path | None, bool, str]:
    """``(folder, writable, why)``: the cache folder if it can be trusted (else None and why
    not), and whether this process can add libraries to it."""
    d = Path(os.environ.get("CASVOICE_CACHE", Path.home() / ".cache" / "casvoice"))
    try:
        d = cache_dir()
        st = os.stat(d)
    except FileExistsError:
        return None, False, f"casvoice cache path {d} is not a folder"
    except OSError as exc:
        return None, False, f"casvoice cache folder {d} cannot be created ({exc.strerror or exc})"
    if not stat.S_ISDIR(st.st_mode):
        return None, False, f"casvoice cache path {d} is not a folder"
    why = _untrusted(st)
    if why is not None:
        return None, False, f"refusing the casvoice cache folder {d}: it {why}; {_fix(d)}"
    # os.access, not the mode bits: it also sees read-only mounts (and root's exemption).
    return d, os.access(d, os.W_OK | os.X_OK), ""


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _read_trusted(path: Path) -> tuple[str, bytes | str]:
    """``("ok", bytes)``, ``("missing", "")``, ``("untrusted", why)`` or ``("bad", why)``.

    The trust check uses fstat of the descriptor that is read, so the bytes checked are the
    bytes of the file that was vetted.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        return "missing", ""
    except OSError as exc:
        return "bad", f"cannot be opened ({exc.strerror or exc})"
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            return "bad", "is not a regular file"
        why = _untrusted(st)
        if why is not None:
            return "untrusted", why
        try:
            return "ok", fh.read()
        except OSError as exc:
            return "bad", f"cannot be read ({exc.strerror or exc})"


def _inspect(lib: Path) -> tuple[str, str]:
    """``(state, why)``: may ``lib`` be loaded? state is "ok", "missing" (no library),
    "untrusted" (it or its digest file fails the trust check) or "corrupt" (no digest file,
    or the SHA-256 of its bytes differs from the digest file's)."""
    state, data = _read_trusted(lib)
    if state == "missing":
        return "missing", ""
    if state != "ok":
        return ("untrusted" if state == "untrusted" else "corrupt"), f"{lib} {data}"
    side = _sidecar(lib)
    s_state, s_data = _read_trusted(side)
    if s_state == "missing":
        return "corrupt", f"{lib} has no digest file {side.name} (made by an older casvoice?)"
    if s_state != "ok":
        return ("untrusted" if s_state == "untrusted" else "corrupt"), f"{side} {s_data}"
    fields = s_data.decode("ascii", "replace").split()
    expected = fields[0].lower() if fields else ""
    actual = hashlib.sha256(data).hexdigest()
    if actual != expected:
        return "corrupt", (
            f"{lib} ({len(data)} bytes) does not match its digest file {side.name} "
            "(truncated or overwritten?)"
        )
    return "ok", ""


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``path`` through a temporary file in the same folder and ``os.replace``, so
    concurrent processes (sweeps) never see a half-written file. Mode 0600 (mkstemp). No
    fsync: a file left short by a crash fails the digest check and is rebuilt."""
    fd, part = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(part, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(part)
        raise


def _publish(built: Path, lib: Path) -> None:
    """Install ``built`` as ``lib``, then its digest file (raises OSError)."""
    data = built.read_bytes()
    _atomic_write(lib, data)
    # The digest goes second: a reader that sees the new library before its digest file
    # rebuilds it (same bytes: the compile is deterministic) instead of loading it unchecked.
    _atomic_write(_sidecar(lib), f"{hashlib.sha256(data).hexdigest()}  {lib.name}\n".encode())


def _private_dir() -> Path:
    """A fresh folder of this process only (``tempfile.mkdtemp``: mode 0700), removed at
    exit; made again if it was deleted meanwhile (raises OSError)."""
    pid = os.getpid()
    d = _PRIVATE.get(pid)
    if d is None or not d.is_dir():
        d = Path(tempfile.mkdtemp(prefix="casvoice-"))
        _PRIVATE[pid] = d
        atexit.register(_remove_private, pid, d)
    return d


def _remove_private(pid: int, d: Path) -> None:
    if os.getpid() == pid:  # not in a forked child: the parent still uses it
        shutil.rmtree(d, ignore_errors=True)


def _load(name: str, lib: Path) -> ca.Function | str:
    """``casadi.external`` of a library that passed ``_inspect``, or the error text.

    Between the check and dlopen only the owner can change the file (the trust check), and
    our own writes replace files atomically, never in place.
    """
    try:
        fun = ca.external(name, str(lib))
    except (RuntimeError, OSError) as exc:
        return str(exc).strip().splitlines()[-1][:300] if str(exc).strip() else repr(exc)
    _LOADED[name] = lib
    return fun


# ---- recipes: what a spawned worker may load without building the function again --------
#: The library each compiled function of this process was loaded from, by function name.
_LOADED: dict[str, Path] = {}
#: Builder recipes (a builder's name and arguments, e.g. "coupled-chunk:accurate:101:...")
#: → (function name, library) in this process.
_RECIPES: dict[str, tuple[str, str]] = {}
#: The environment variable through which a process hands its recipes to the processes it
#: spawns (a sweep's workers): building the coupled chunk's graph and C source only to find
#: its library in the cache costs a worker ~1.5 s before its first point.
RECIPES_ENV = "CASVOICE_RECIPES"


_FINGERPRINT: list[str] = []


def code_fingerprint() -> str:
    """What a recipe's function depends on besides its arguments: the bytes of casvoice's
    own source (every module: any change of the code that builds a graph invalidates every
    recipe), CasADi's version, the compiler and its flags, and the CPU (SHA-256, hex)."""
    if not _FINGERPRINT:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parents[1]
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes() + b"\0")
        h.update(" ".join([ca.__version__, str(c_compiler()), *CFLAGS, cpu_tag()]).encode())
        _FINGERPRINT.append(h.hexdigest())
    return _FINGERPRINT[0]


def _recipe_index(recipe: str, shared: Path) -> Path:
    """The cache's index file of ``recipe`` for this code (:func:`code_fingerprint`)."""
    key = hashlib.sha256((recipe + "\0" + code_fingerprint()).encode()).hexdigest()[:24]
    return shared / f"recipe-{key}.json"


def _compiling() -> bool:
    return os.environ.get("CASVOICE_NO_COMPILE", "") not in ("1", "true", "yes")


def remember_recipe(recipe: str, fun: ca.Function) -> None:
    """Note that ``fun``, compiled, is what ``recipe`` builds (nothing for an interpreted
    function): for this process's children (:data:`RECIPES_ENV`) and, when its library is
    in the shared cache, in the cache's index, for later processes."""
    lib = _LOADED.get(fun.name())
    if lib is None:
        return
    _RECIPES[recipe] = (fun.name(), str(lib))
    shared, writable, _ = _shared_cache()
    if shared is not None and writable and lib.parent == shared:
        with contextlib.suppress(OSError):
            _atomic_write(_recipe_index(recipe, shared),
                          json.dumps({"name": fun.name(), "library": lib.name}).encode())


def recipe_function(recipe: str) -> ca.Function | None:
    """The compiled function built for ``recipe`` before — by this process, by a parent
    (handed down through :data:`RECIPES_ENV`) or by any earlier process with this very code
    (the cache's index, :func:`code_fingerprint`) — loaded after the same trust and digest
    checks as every cached library, without building its graph or its C source (seconds
    for the coupled chunk); None when there is none, it fails them, or compiling is off
    (``CASVOICE_NO_COMPILE``): the caller then builds the function."""
    if not _compiling():
        return None
    entry = _RECIPES.get(recipe)
    if entry is None:
        try:
            entry = json.loads(os.environ.get(RECIPES_ENV) or "{}").get(recipe)
        except (ValueError, AttributeError):
            entry = None
    if entry is None:
        shared, _, _ = _shared_cache()
        if shared is not None:
            state, data = _read_trusted(_recipe_index(recipe, shared))
            with contextlib.suppress(ValueError, AttributeError, TypeError, KeyError):
                if state == "ok":
                    d = json.loads(data)
                    entry = (str(d["name"]), str(shared / Path(str(d["library"])).name))
    if not (isinstance(entry, (list, tuple)) and len(entry) == 2):
        return None
    name, lib = str(entry[0]), Path(entry[1])
    if _inspect(lib)[0] != "ok":
        return None
    fun = _load(name, lib)
    if not isinstance(fun, ca.Function):
        return None
    # found by a parent or in the index: this process's children get it handed down too
    _RECIPES.setdefault(recipe, (name, str(lib)))
    return fun


def recipes_for_children() -> str:
    """This process's recipes as the value of :data:`RECIPES_ENV` for the processes it
    spawns."""
    return json.dumps(_RECIPES)


def _build(cc: str, src: Path, out: Path) -> str | None:
    """Compile ``src`` into ``out``; None, or the failing command and its stderr."""
    cmd = [cc, *CFLAGS, str(src), "-o", str(out), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        cmd = [cc, *PORTABLE_CFLAGS, str(src), "-o", str(out), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        return f"{' '.join(cmd)}: {res.stderr[:500]}"
    return None


def recipe_compiled(recipe: str, build, compile: bool | None = None) -> tuple[ca.Function, bool]:
    """``(function, compiled?)`` that ``recipe`` names: the library built for it before
    (:func:`recipe_function`: a sweep's worker loads its parent's), else ``build()`` (a
    callable returning the graph) compiled by :func:`compile_function` and remembered for
    this process' children and later processes."""
    if compile is not False:
        handed = recipe_function(recipe)
        if handed is not None:
            return handed, True
    out = compile_function(build(), compile=compile)
    if out[1]:
        remember_recipe(recipe, out[0])
    return out


def compile_function(fun: ca.Function, *, compile: bool | None = None) -> tuple[ca.Function, bool]:
    """Compile ``fun`` to a cached shared library; returns ``(function, compiled?)``.

    ``compile=None`` compiles unless ``CASVOICE_NO_COMPILE`` is 1/true/yes. The cached
    library is loaded only after the trust and digest checks of the module docstring; a
    library failing them is rebuilt (corrupt) or built in a private folder (untrusted cache,
    unusable cache), each with a RuntimeWarning.
    """
    if compile is None:
        compile = os.environ.get("CASVOICE_NO_COMPILE", "") not in ("1", "true", "yes")
        if not compile:
            _warn_once(
                "no-compile",
                f"CASVOICE_NO_COMPILE is set: running the interpreted CasADi functions, {SLOWER}",
            )
    if not compile:
        return fun, False
    cc = c_compiler()
    if cc is None:
        _warn_once(
            "no-cc",
            "no C compiler found (set $CC or install gcc): running the interpreted CasADi "
            f"functions, {SLOWER}",
        )
        return fun, False
    name = fun.name()
    with tempfile.TemporaryDirectory() as tmp:
        cgen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cgen.add(fun)
        src_path = Path(cgen.generate(tmp + os.sep))
        source = src_path.read_bytes()
        key = source + " ".join([cc, *CFLAGS, cpu_tag()]).encode()
        digest = hashlib.sha256(key).hexdigest()[:20]
        fname = f"{name}_{digest}.so"
        private = "; compiling into a private temporary folder of this process instead"

        shared, writable, why = _shared_cache()
        lib = None
        if shared is None:
            _warn_once(f"cache:{why}", why + private)
        else:
            lib = shared / fname
            state, why = _inspect(lib)
            if state == "ok":
                loaded = _load(name, lib)
                if isinstance(loaded, ca.Function):
                    return loaded, True
                _warn_once(
                    f"load:{lib}", f"cannot load the cached library {lib} ({loaded})" + private
                )
                lib = None
            elif state == "untrusted":
                _warn_once(
                    f"trust:{lib}",
                    f"refusing to load the cached library: {why}; {_fix(lib)}" + private,
                )
                lib = None
            elif state == "corrupt":
                _warn_once(
                    f"corrupt:{lib}",
                    f"cached library failed its integrity check: {why}; rebuilding it",
                )
            if lib is not None and not writable:
                _warn_once(
                    f"readonly:{shared}",
                    f"casvoice cache folder {shared} is not writable" + private,
                )
                lib = None

        tmp_lib = Path(tmp) / fname
        err = _build(cc, src_path, tmp_lib)
        if err is not None:
            _warn_once(
                f"cc:{err}",
                f"C compilation failed ({err}); running the interpreted CasADi function, {SLOWER}",
            )
            return fun, False

        if lib is not None:
            try:
                try:
                    _publish(tmp_lib, lib)
                except FileNotFoundError:  # the cache folder was deleted: make it again
                    cache_dir()
                    _publish(tmp_lib, lib)
                state, why = _inspect(lib)
                if state == "missing":  # the folder was deleted between publish and load
                    why = f"{lib} vanished after it was written (cache folder deleted?)"
                loaded = _load(name, lib) if state == "ok" else why
            except OSError as exc:
                loaded = f"cannot write {lib}: {exc.strerror or exc}"
            if isinstance(loaded, ca.Function):
                return loaded, True
            _warn_once(f"publish:{lib}", f"casvoice cache: {loaded}" + private)

        try:
            plib = _private_dir() / fname
            if _inspect(plib)[0] != "ok":
                _publish(tmp_lib, plib)
            state, why = _inspect(plib)
            loaded = _load(name, plib) if state == "ok" else why
        except OSError as exc:
            loaded = f"no private folder ({exc.strerror or exc})"
        if isinstance(loaded, ca.Function):
            return loaded, True
        _warn_once(
            f"private:{loaded}",
            f"cannot load the compiled library ({loaded}); running the interpreted CasADi "
            f"function, {SLOWER}",
        )
        return fun, False
