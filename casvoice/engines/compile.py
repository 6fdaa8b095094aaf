"""Turn a one-step function into a fast chunked simulator, compiled to C once and cached.

``unrolled_chunk(step, n_inner, n_outer)`` inlines ``n_inner`` step calls into one MX graph
and iterates it with ``mapaccum`` (a few hundred graph nodes per chunk, not one per step, so
build and compile times stay small). ``compile_function`` writes C
with CasADi's code generator, compiles it with the system C compiler (``cc``/``gcc``,
``-O3``) into a shared library named by the SHA-256 of the C source, and loads it with
``casadi.external``. A second run with the same model structure loads the cached library
without recompiling. Without a C compiler (or with ``CASVOICE_NO_COMPILE=1``) the
interpreted CasADi function is returned, with a warning.

Cache folder: ``$CASVOICE_CACHE`` or ``~/.cache/casvoice``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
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
    d = Path(os.environ.get("CASVOICE_CACHE", Path.home() / ".cache" / "casvoice"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def c_compiler() -> str | None:
    """The C compiler to use, or None (``$CC``, then cc, gcc, clang)."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def unrolled_chunk(step: ca.Function, n_inner: int, n_outer: int, name: str,
                   snapshots: bool = False) -> ca.Function:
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


def compile_function(fun: ca.Function, *, compile: bool | None = None) -> tuple[ca.Function, bool]:
    """Compile ``fun`` to a cached shared library; returns ``(function, compiled?)``."""
    if compile is None:
        compile = os.environ.get("CASVOICE_NO_COMPILE", "") not in ("1", "true", "yes")
    if not compile:
        return fun, False
    cc = c_compiler()
    if cc is None:
        warnings.warn(
            "no C compiler found (set $CC or install gcc): running the interpreted CasADi "
            "function, about 4x slower",
            RuntimeWarning,
            stacklevel=2,
        )
        return fun, False
    name = fun.name()
    with tempfile.TemporaryDirectory() as tmp:
        cgen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        cgen.add(fun)
        src_path = Path(cgen.generate(tmp + os.sep))
        source = src_path.read_bytes()
        digest = hashlib.sha256(source + " ".join([cc, *CFLAGS, cpu_tag()]).encode()).hexdigest()[:20]
        lib = cache_dir() / f"{name}_{digest}.so"
        if not lib.exists():
            tmp_lib = Path(tmp) / lib.name
            cmd = [cc, *CFLAGS, str(src_path), "-o", str(tmp_lib), "-lm"]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                cmd = [cc, *PORTABLE_CFLAGS, str(src_path), "-o", str(tmp_lib), "-lm"]
                res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                warnings.warn(
                    f"C compilation failed ({' '.join(cmd)}): {res.stderr[:500]}; "
                    "running the interpreted CasADi function",
                    RuntimeWarning,
                    stacklevel=2,
                )
                return fun, False
            # Atomic publish, so concurrent processes (sweeps) never load a half-written file.
            fd, part = tempfile.mkstemp(dir=cache_dir(), suffix=".part")
            os.close(fd)
            shutil.copyfile(tmp_lib, part)
            os.replace(part, lib)
    return ca.external(name, str(lib)), True
