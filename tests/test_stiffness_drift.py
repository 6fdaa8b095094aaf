"""casvoice/_generated/stiffness.py matches derivations/stiffness.py (numerically, by hash)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from casvoice._generated import stiffness as gen
from derivations import stiffness as deriv
from derivations._emit import render, source_hash

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "derivations" / "stiffness.py"


@pytest.fixture(scope="module")
def fresh():
    return {g.name: g for g in deriv.derive()}


def test_source_hash():
    assert gen.SOURCE_SHA256 == source_hash(SOURCE), (
        "derivations/stiffness.py changed: run `python -m derivations stiffness`"
    )
    assert gen.SOURCE == "derivations/stiffness.py"


def test_same_functions(fresh):
    emitted = {n for n in dir(gen) if callable(getattr(gen, n)) and n != "pick"}
    assert emitted == set(fresh)


def _point(rng):
    m1, m2, m3 = 1e-4 * rng.uniform(0.3, 2.0, 3)
    L = 6.8e-3 * rng.uniform(0.7, 1.3)
    f1 = rng.uniform(50.0, 400.0)
    ratio = rng.uniform(1.02, 3.0)
    lo, hi = gen.admissible_l_ratio(ratio, m1, m2, m3)
    q = rng.uniform(lo, min(hi, 0.5))  # inside: D > 0 so the branches are finite
    return {
        "m1": m1, "m2": m2, "m3": m3, "L": L, "l": q * L, "f1": f1, "f2": ratio * f1,
        "f": rng.uniform(10.0, 500.0), "k1": rng.uniform(20.0, 800.0),
        "k2": rng.uniform(20.0, 800.0), "s": rng.uniform(-2000.0, 2000.0),
        "ratio": ratio, "q": q,
    }


def _flat(x):
    return np.array(x, dtype=float).ravel()


def test_numerically_equal_at_random_points(fresh):
    rng = np.random.default_rng(20240607)
    for g in fresh.values():
        fn = sp.lambdify(g.args, g.expr, modules="numpy")
        for _ in range(25):
            pt = _point(rng)
            args = [pt[str(a)] for a in g.args]
            want = _flat(fn(*args))
            got = _flat(getattr(gen, g.name)(*args))
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=0, err_msg=g.name)


def test_render_in_memory_matches_file(fresh):
    text = render("stiffness", SOURCE, list(fresh.values()), deriv.CONSTANTS)
    ns: dict = {}
    exec(compile(text, "<regenerated stiffness>", "exec"), ns)
    rng = np.random.default_rng(7)
    for name, g in fresh.items():
        for _ in range(5):
            pt = _point(rng)
            args = [pt[str(a)] for a in g.args]
            np.testing.assert_allclose(_flat(ns[name](*args)), _flat(getattr(gen, name)(*args)),
                                       rtol=1e-12, err_msg=name)


def test_casadi_backend_agrees():
    import casadi as ca

    rng = np.random.default_rng(3)
    pt = _point(rng)
    names = ("f1", "f2", "m1", "m2", "m3", "L", "l")
    x = ca.SX.sym("x", len(names))
    br = gen.stiffness_branches(*(x[i] for i in range(len(names))))
    fn = ca.Function("br", [x], [ca.vertcat(*[v for b in br for v in b])])
    got = np.array(fn([pt[n] for n in names])).ravel()
    np.testing.assert_allclose(got, _flat(gen.stiffness_branches(*(pt[n] for n in names))),
                               rtol=1e-12)
