"""The compile cache: corrupt, untrusted, unusable or vanishing caches never crash a run.

Every test compiles a one-line function (``x -> sin(x)*k``) into its own ``tmp_path`` cache.
Libraries that a test corrupts are copied from templates built in a subprocess, so this
process never has them mapped: truncating a library that is loaded in the process would
kill it with SIGBUS (the fault under test), and glibc's dlopen returns an already-loaded
library by path, which would hide whether the rebuilt file is the one loaded.
The suite runs as root, which ignores permission bits; the read-only cases therefore
patch ``os.access`` or make the cache path a file.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import casadi as ca
import pytest

import casvoice.engines.compile as cm

NAME = "cvtest_f"
X0 = 0.5


def make_fun(k: float = 2.0) -> ca.Function:
    x = ca.SX.sym("x")
    return ca.Function(NAME, [x], [ca.sin(x) * k])


def value(f: ca.Function) -> float:
    return float(f(X0))


def only_lib(folder: Path) -> Path:
    (lib,) = folder.glob("*.so")
    return lib


def sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def digest_ok(lib: Path) -> bool:
    return sidecar(lib).read_text().split()[0] == hashlib.sha256(lib.read_bytes()).hexdigest()


BUILD = f"""
import os, sys, casadi as ca
from casvoice.engines.compile import compile_function
for k, folder in ((2.0, sys.argv[1]), (3.0, sys.argv[2])):
    os.environ["CASVOICE_CACHE"] = folder
    x = ca.SX.sym("x")
    f, compiled = compile_function(ca.Function({NAME!r}, [x], [ca.sin(x) * k]))
    assert compiled
"""


@pytest.fixture(scope="module")
def templates(tmp_path_factory) -> tuple[Path, Path]:
    """Cache folders holding the library of sin(x)*2 and of sin(x)*3, built elsewhere."""
    root = tmp_path_factory.mktemp("templates")
    two, three = root / "two", root / "three"
    subprocess.run([sys.executable, "-c", BUILD, str(two), str(three)], check=True)
    return two, three


@pytest.fixture(autouse=True)
def fresh_state(monkeypatch):
    """Each test sees its warnings and gets its own private fallback folder."""
    monkeypatch.setattr(cm, "_WARNED", set())
    monkeypatch.setattr(cm, "_PRIVATE", {})
    monkeypatch.delenv("CASVOICE_NO_COMPILE", raising=False)


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "cache"
    monkeypatch.setenv("CASVOICE_CACHE", str(d))
    return d


@pytest.fixture
def seeded(cache, templates) -> Path:
    """``cache`` with a copy of the sin(x)*2 library and its digest file."""
    shutil.copytree(templates[0], cache)
    return cache


def test_fresh_cache_is_private_and_has_digests(cache):
    f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))
    assert cache.stat().st_mode & 0o777 == 0o700
    lib = only_lib(cache)
    assert digest_ok(lib)
    assert lib.stat().st_mode & 0o077 == 0


def test_valid_library_is_loaded_without_rebuild(seeded, monkeypatch):
    monkeypatch.setattr(cm, "_build", lambda *a: pytest.fail("rebuilt a valid library"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))


@pytest.mark.parametrize("fault", ["truncated", "garbage", "empty", "no digest file"])
def test_corrupt_library_is_rebuilt(seeded, fault):
    lib = only_lib(seeded)
    good = lib.read_bytes()
    if fault == "no digest file":
        sidecar(lib).unlink()
    else:
        lib.write_bytes(
            {"truncated": good[:5000], "garbage": b"\x7fELF junk" * 100, "empty": b""}[fault]
        )
    with pytest.warns(RuntimeWarning, match="integrity check.*rebuilding it"):
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))
    assert lib.read_bytes() == good and digest_ok(lib)
    with warnings.catch_warnings():  # republished: the next call loads it silently
        warnings.simplefilter("error")
        cm.compile_function(make_fun())


def test_truncated_library_does_not_kill_the_process(seeded):
    """The reliability probe: a library truncated to 5000 bytes died with SIGBUS (135)."""
    lib = only_lib(seeded)
    os.truncate(lib, 5000)
    code = (
        "import casadi as ca\n"
        "from casvoice.engines.compile import compile_function\n"
        f"x = ca.SX.sym('x'); f, c = compile_function(ca.Function({NAME!r}, [x], [ca.sin(x)*2]))\n"
        f"print(c, float(f({X0})))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    compiled, val = res.stdout.split()
    assert compiled == "True" and float(val) == pytest.approx(2 * math.sin(X0))
    assert "integrity check" in res.stderr
    assert digest_ok(lib)


def plant(cache: Path, templates) -> Path:
    """Put the sin(x)*3 library, with a matching digest file, under sin(x)*2's name: what an
    attacker with write access to the cache could do. Loading it gives the wrong value."""
    shutil.copytree(templates[0], cache)
    lib = only_lib(cache)
    evil = only_lib(templates[1]).read_bytes()
    lib.write_bytes(evil)
    sidecar(lib).write_text(f"{hashlib.sha256(evil).hexdigest()}  {lib.name}\n")
    for p in (cache, lib, sidecar(lib)):
        os.chmod(p, 0o700 if p.is_dir() else 0o600)
    return lib


def test_planted_library_in_a_private_cache_is_what_gets_loaded(cache, templates):
    """Control for the next test: the planted library does load when the cache is trusted."""
    plant(cache, templates)
    f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(3 * math.sin(X0))


@pytest.mark.parametrize(
    "target, change, message",
    [
        ("dir", "g+w", r"cache folder .* writable by group/others \(mode 720\)"),
        ("dir", "o+w", r"cache folder .* writable by group/others \(mode 702\)"),
        ("lib", "g+w", r"refusing to load .*\.so is writable by group/others"),
        ("sidecar", "o+w", r"refusing to load .*\.so\.sha256 is writable by group/others"),
        ("dir", "chown", r"cache folder .* is owned by uid 12345"),
        ("lib", "chown", r"refusing to load .*\.so is owned by uid 12345"),
    ],
)
def test_untrusted_cache_is_not_loaded_from(cache, templates, target, change, message):
    lib = plant(cache, templates)
    path = {"dir": cache, "lib": lib, "sidecar": sidecar(lib)}[target]
    if change == "chown":
        if os.geteuid() != 0:
            pytest.skip("chown to another user needs root")
        os.chown(path, 12345, -1)
    else:
        os.chmod(path, path.stat().st_mode | (0o020 if change == "g+w" else 0o002))
    with pytest.warns(RuntimeWarning, match=message) as rec:
        f, compiled = cm.compile_function(make_fun())
    text = str(rec[0].message)
    assert f"chmod go-w {lib if target == 'sidecar' else path}`" in text
    assert "CASVOICE_CACHE" in text and "private temporary folder" in text
    # Compiled anew in the private folder: the right function, not the planted one.
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))
    assert only_lib(cm._PRIVATE[os.getpid()]).name == lib.name
    assert cm._PRIVATE[os.getpid()].stat().st_mode & 0o777 == 0o700


def test_cache_path_that_is_a_file(cache):
    cache.write_text("not a folder")
    with pytest.warns(RuntimeWarning, match="is not a folder.*private temporary folder"):
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))
    assert cache.read_text() == "not a folder"


def test_cache_under_a_file_cannot_be_created(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("CASVOICE_CACHE", str(tmp_path / "file" / "cache"))
    with pytest.warns(RuntimeWarning, match="cannot be created.*private temporary folder"):
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))


def deny_write(monkeypatch, folder: Path):
    """What a read-only folder looks like to a non-root user (root ignores the mode bits)."""
    real = os.access
    monkeypatch.setattr(
        cm.os, "access", lambda p, mode, **kw: False if Path(p) == folder else real(p, mode, **kw)
    )


def test_read_only_empty_cache(cache, monkeypatch):
    cache.mkdir(mode=0o500)
    deny_write(monkeypatch, cache)
    with pytest.warns(RuntimeWarning, match="is not writable.*private temporary folder"):
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))
    assert list(cache.iterdir()) == []


def test_read_only_cache_with_a_valid_library_is_used(seeded, monkeypatch):
    deny_write(monkeypatch, seeded)
    monkeypatch.setattr(cm, "_build", lambda *a: pytest.fail("rebuilt a valid library"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root ignores mode bits")
def test_read_only_cache_really(cache):
    cache.mkdir(mode=0o500)
    try:
        with pytest.warns(RuntimeWarning, match="is not writable"):
            f, compiled = cm.compile_function(make_fun())
    finally:
        cache.chmod(0o700)
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))


def test_cache_deleted_between_calls(cache):
    cm.compile_function(make_fun(2.0))
    shutil.rmtree(cache)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f, compiled = cm.compile_function(make_fun(5.0))
    assert compiled and value(f) == pytest.approx(5 * math.sin(X0))
    assert cache.stat().st_mode & 0o777 == 0o700 and digest_ok(only_lib(cache))


def test_cache_deleted_before_publish(cache, monkeypatch):
    real, calls = cm._publish, []

    def publish(built, lib):
        if not calls:
            shutil.rmtree(lib.parent)
        calls.append(lib)
        real(built, lib)

    monkeypatch.setattr(cm, "_publish", publish)
    f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))
    assert digest_ok(only_lib(cache))  # the folder was made again


def test_cache_deleted_between_compile_and_load(cache, monkeypatch):
    real = cm._publish

    def publish(built, lib):
        real(built, lib)
        if lib.parent == cache:
            shutil.rmtree(cache)

    monkeypatch.setattr(cm, "_publish", publish)
    with pytest.warns(RuntimeWarning, match="vanished.*private temporary folder"):
        f, compiled = cm.compile_function(make_fun())
    assert compiled and value(f) == pytest.approx(2 * math.sin(X0))


def test_no_compile_warns_once_with_the_slowdown(monkeypatch):
    monkeypatch.setenv("CASVOICE_NO_COMPILE", "1")
    fun = make_fun()
    with pytest.warns(RuntimeWarning, match=r"CASVOICE_NO_COMPILE.*interpreted.*10-25x slower"):
        assert cm.compile_function(fun) == (fun, False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert cm.compile_function(fun) == (fun, False)
        assert cm.compile_function(fun, compile=False) == (fun, False)  # asked for: silent


def test_no_compiler_uses_the_same_phrase(cache, monkeypatch):
    monkeypatch.setattr(cm, "c_compiler", lambda: None)
    fun = make_fun()
    with pytest.warns(RuntimeWarning, match="no C compiler.*" + re.escape(cm.SLOWER)):
        assert cm.compile_function(fun) == (fun, False)


HANDED_DOWN = r"""
import json, os, sys
import numpy as np
import casvoice.engines.coupled as C

def refuse(*a, **k):
    raise AssertionError("the worker built the step again")

C.step_function = refuse  # building the chunk here would fail: it must be handed down
F, compiled = C.chunk_function("accurate", 101)
z = np.array(json.loads(sys.argv[1])); p = np.array(json.loads(sys.argv[2]))
q = np.array(json.loads(sys.argv[3]))
print(json.dumps([compiled, np.asarray(F(z, p, q)[0]).ravel().tolist()]))
"""


def test_a_spawned_worker_loads_the_parents_chunk_without_building_it():
    """The sweep's workers get the libraries their parent compiled (RECIPES_ENV): a child
    whose graph builder is disabled still gets the compiled chunk, and it computes what the
    parent's does; a handed-down entry that fails the trust and digest checks is not loaded
    (None: the caller builds the function itself), nor does it fall back on anything else."""
    import json

    import numpy as np

    import casvoice.engines.coupled as C
    from casvoice.engines.coupled import P_LAYOUT, state_layout
    from casvoice.engines.scheme import get_scheme

    F, compiled = C.chunk_function("accurate", 101)
    assert compiled and cm.recipes_for_children() != "{}"
    rng = np.random.default_rng(1)
    z = rng.standard_normal(state_layout(get_scheme("accurate"), 101).size) * 1e-6
    p = rng.uniform(0.5, 1.5, F.size1_in(1))
    q = rng.uniform(0.5, 1.5, F.size1_in(2))
    z[state_layout(get_scheme("accurate"), 101)["mode"]] = 1.0
    mine = np.asarray(F(z, p, q)[0]).ravel()
    env = {**os.environ, cm.RECIPES_ENV: cm.recipes_for_children()}
    out = subprocess.run([sys.executable, "-c", HANDED_DOWN, json.dumps(z.tolist()),
                          json.dumps(p.tolist()), json.dumps(q.tolist())], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    compiled_child, theirs = json.loads(out.stdout.strip().splitlines()[-1])
    assert compiled_child
    np.testing.assert_array_equal(np.asarray(theirs), mine)
    assert P_LAYOUT.size == F.size1_in(1)
    # a forged entry: a file that is no library of the cache's
    recipe = next(k for k in json.loads(cm.recipes_for_children())
                  if k.startswith("coupled-chunk:accurate:101:"))
    forged = Path(os.environ.get("CASVOICE_CACHE", "")) / "not-a-library.so"
    old = os.environ.get(cm.RECIPES_ENV)
    saved = dict(cm._RECIPES)
    try:
        cm._RECIPES.clear()
        os.environ[cm.RECIPES_ENV] = json.dumps({recipe: ["f", str(forged)]})
        assert cm.recipe_function(recipe) is None
        os.environ[cm.RECIPES_ENV] = "not json"  # ignored: the cache's own index decides
        f = cm.recipe_function(recipe)
        assert f is None or f.name() == F.name()
    finally:
        cm._RECIPES.update(saved)
        if old is None:
            os.environ.pop(cm.RECIPES_ENV, None)
        else:
            os.environ[cm.RECIPES_ENV] = old


def test_a_later_process_loads_the_chunk_from_the_cache_index_without_building_it():
    """With no parent to hand it down, a process with the same code finds the chunk in the
    cache's recipe index (its graph is never built); with compiling off it is not loaded
    from there (the caller builds the interpreted function, as compile_function would)."""
    import casvoice.engines.coupled as C

    F, compiled = C.chunk_function("accurate", 101)  # writes the index where the cache is shared
    assert compiled
    env = {k: v for k, v in os.environ.items() if k != cm.RECIPES_ENV}
    code = ("import casvoice.engines.coupled as C\n"
            "def refuse(*a, **k):\n    raise AssertionError('built')\n"
            "C.step_function = refuse\n"
            "F, ok = C.chunk_function('accurate', 101)\nprint(ok)\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "True", out.stderr
    recipe = next(k for k in cm._RECIPES if k.startswith("coupled-chunk:accurate:101:"))
    os.environ["CASVOICE_NO_COMPILE"] = "1"
    try:
        assert cm.recipe_function(recipe) is None
    finally:
        del os.environ["CASVOICE_NO_COMPILE"]
