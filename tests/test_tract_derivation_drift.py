"""casvoice/_generated/webster.py matches derivations/webster.py: numerically (fresh SymPy
results vs the generated functions at random points) and by source hash."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
import sympy as sp

from casvoice._generated import webster as gen
from derivations import webster
from derivations._emit import source_hash

ITEMS = webster.derive()


def test_source_hash_matches():
    from pathlib import Path

    assert gen.SOURCE_SHA256 == source_hash(Path(webster.__file__)), (
        "derivations/webster.py changed: run `python -m derivations webster`")


@pytest.mark.parametrize("item", ITEMS, ids=[g.name for g in ITEMS])
def test_generated_function_matches_fresh_sympy(item):
    rng = np.random.default_rng(zlib.crc32(item.name.encode()))
    fresh = sp.lambdify(item.args, item.expr, "numpy")
    func = getattr(gen, item.name)
    for _ in range(5):
        x = rng.uniform(0.1, 3.0, size=len(item.args))
        want = np.array(fresh(*x), dtype=float)
        got = np.array(func(*x), dtype=float)
        assert np.allclose(got, want, rtol=1e-13, atol=0), item.name
    # Vectorised (arrays), as the FEM uses them: entry j equals the scalar evaluation.
    xs = [rng.uniform(0.1, 3.0, size=7) for _ in item.args]
    got = func(*xs)
    for j in range(7):
        want = np.array(fresh(*[x[j] for x in xs]), dtype=float)
        assert np.allclose(np.array(_take(got, j), dtype=float), want, rtol=1e-13, atol=0)


def _take(nested, j):
    if isinstance(nested, (tuple, list)):
        return [_take(x, j) for x in nested]
    return np.asarray(nested)[j]


def test_every_generated_function_is_derived():
    names = {g.name for g in ITEMS}
    public = {n for n, v in vars(gen).items() if callable(v) and not n.startswith("_")
              and v.__module__ == gen.__name__}
    assert public == names


@pytest.mark.slow
def test_symbolic_checks_pass():
    webster.check()


def test_render_is_deterministic():
    """Regenerating in memory gives exactly the checked-in text (same SymPy version)."""
    from pathlib import Path

    from derivations import _emit

    if gen.SYMPY_VERSION != sp.__version__:
        pytest.skip("generated with another SymPy version; the numeric check covers drift")
    text = _emit.render("webster", Path(webster.__file__), ITEMS, webster.CONSTANTS)
    assert text == Path(gen.__file__).read_text()
