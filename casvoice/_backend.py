"""Two tiny math namespaces so that the generated formulas run on NumPy arrays and CasADi SX/MX.

The code in :mod:`casvoice._generated` calls ``B.log1p``, ``B.sqrt``, ``B.if_else`` … on a
namespace ``B`` it is given; :func:`pick` chooses the namespace from the argument types.
The tract's steps (:mod:`casvoice.tract.steps`) also stack rows (``B.vertcat``, of vectors
or of column blocks (n, k) alike) and factorise and solve symmetric positive definite
tridiagonal systems (``B.ldl_factor``, ``B.ldl_solve``: LAPACK on NumPy, the O(N) recursion
built into the graph on CasADi).
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np


def _np_ldl_factor(d, e):
    """LDLᵀ of the tridiagonal (d, e) by LAPACK ``dpttrf``: (D, l)."""
    from scipy.linalg import lapack  # on demand: the glottis alone never needs SciPy

    D, l, info = lapack.dpttrf(np.asarray(d, float), np.asarray(e, float))
    if info != 0:
        raise np.linalg.LinAlgError(f"tridiagonal matrix not positive definite (info={info})")
    return D, l


def _np_ldl_solve(D, l, b):
    """x of (L D Lᵀ) x = b by LAPACK ``dpttrs``; ``b`` a vector or columns (n, k)."""
    from scipy.linalg import lapack

    x, info = lapack.dpttrs(D, l, np.asarray(b, float))
    return x


def _ca_ldl_factor(d, e):
    """The same recursion symbolically: D_0 = d_0, l_i = e_i/D_i, D_{i+1} = d_{i+1} − l_i e_i."""
    n = d.shape[0]
    D = [d[0]]
    l = []
    for i in range(n - 1):
        l.append(e[i] / D[i])
        D.append(d[i + 1] - l[i] * e[i])
    return ca.vertcat(*D), ca.vertcat(*l)


def _ca_ldl_solve(D, l, b):
    """Forward and back substitution with the factors of :func:`_ca_ldl_factor`."""
    n = b.shape[0]
    y = [b[0]]
    for i in range(1, n):
        y.append(b[i] - l[i - 1] * y[i - 1])
    x = [None] * n
    x[n - 1] = y[n - 1] / D[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = y[i] / D[i] - l[i] * x[i + 1]
    return ca.vertcat(*x)


NUMPY = SimpleNamespace(
    name="numpy",
    log=np.log,
    log1p=np.log1p,
    sqrt=np.sqrt,
    fabs=np.abs,
    if_else=lambda c, a, b: np.where(c, a, b),
    fmax=np.maximum,
    fmin=np.minimum,
    vertcat=lambda *parts: np.concatenate(parts, axis=0),
    ldl_factor=_np_ldl_factor,
    ldl_solve=_np_ldl_solve,
)

CASADI = SimpleNamespace(
    name="casadi",
    log=ca.log,
    log1p=ca.log1p,
    sqrt=ca.sqrt,
    fabs=ca.fabs,
    if_else=ca.if_else,
    fmax=ca.fmax,
    fmin=ca.fmin,
    vertcat=ca.vertcat,
    ldl_factor=_ca_ldl_factor,
    ldl_solve=_ca_ldl_solve,
)

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def pick(*args):
    """Return :data:`CASADI` if any argument is a CasADi object, else :data:`NUMPY`."""
    return CASADI if any(isinstance(a, _CASADI_TYPES) for a in args) else NUMPY
