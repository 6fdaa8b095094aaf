"""Two tiny math namespaces so that the generated formulas run on NumPy arrays and CasADi SX/MX.

The code in :mod:`casvoice._generated` calls ``B.log1p``, ``B.sqrt``, ``B.if_else`` … on a
namespace ``B`` it is given; :func:`pick` chooses the namespace from the argument types.
"""

from __future__ import annotations

from types import SimpleNamespace

import casadi as ca
import numpy as np

NUMPY = SimpleNamespace(
    name="numpy",
    log=np.log,
    log1p=np.log1p,
    sqrt=np.sqrt,
    fabs=np.abs,
    if_else=lambda c, a, b: np.where(c, a, b),
    fmax=np.maximum,
    fmin=np.minimum,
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
)

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def pick(*args):
    """Return :data:`CASADI` if any argument is a CasADi object, else :data:`NUMPY`."""
    return CASADI if any(isinstance(a, _CASADI_TYPES) for a in args) else NUMPY
