"""Nonlinear least squares with IPOPT when the residual and its Jacobian come from outside
CasADi's graph (an orbit solved by Newton, say).

``minimise ½‖r(x)‖²  subject to  lbx ≤ x ≤ ubx, lbg ≤ A x ≤ ubg``, with ``r`` and its
Jacobian ``J`` given by one Python function. Both enter IPOPT through
:class:`casadi.Callback`s; the Jacobian callback declares its own derivative zero, so CasADi's
Hessian of the objective is JᵀJ exactly: a Gauss–Newton Hessian, positive semi-definite, that
IPOPT takes as its "exact" Hessian. Near a small-residual optimum this converges as Newton's
method; one (r, J) evaluation serves every IPOPT query at the same x (cached).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np


class _Evaluations:
    """``fun(x) -> (r, J)`` with a small cache by the exact bytes of x."""

    def __init__(self, fun: Callable, size: int = 8, on_evaluation: Callable | None = None):
        self.fun, self.size, self.cache = fun, size, OrderedDict()
        self.count, self.on_evaluation = 0, on_evaluation

    def __call__(self, x) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, float).ravel()
        key = x.tobytes()
        if key not in self.cache:
            self.count += 1
            r, J = self.fun(x)
            self.cache[key] = (np.asarray(r, float), np.asarray(J, float))
            if len(self.cache) > self.size:
                self.cache.popitem(last=False)
            if self.on_evaluation is not None:
                r = self.cache[key][0]
                self.on_evaluation(self.count, 0.5 * float(r @ r))
        return self.cache[key]


class _Jacobian(ca.Callback):
    def __init__(self, ev: _Evaluations, n: int, m: int):
        ca.Callback.__init__(self)
        self.ev, self.n, self.m = ev, n, m
        self.construct("residual_jacobian", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n if i == 0 else self.m, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, self.n)

    def eval(self, arg):
        return [ca.DM(self.ev(np.array(arg[0]))[1])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        # ∂J/∂x := 0: the Hessian CasADi assembles from it is the Gauss–Newton JᵀJ
        ins = [ca.MX.sym("x", self.n), ca.MX.sym("r", self.m),
               ca.MX.sym("J", ca.Sparsity.dense(self.m, self.n))]
        outs = [ca.MX(ca.Sparsity(self.m * self.n, self.n)),
                ca.MX(ca.Sparsity(self.m * self.n, self.m))]
        return ca.Function(name, ins, outs, inames, onames)


class _Residual(ca.Callback):
    def __init__(self, ev: _Evaluations, n: int, m: int):
        ca.Callback.__init__(self)
        self.ev, self.n, self.m = ev, n, m
        self.construct("residual", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.m, 1)

    def eval(self, arg):
        return [ca.DM(self.ev(np.array(arg[0]))[0])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Jacobian(self.ev, self.n, self.m)  # kept alive with the solver
        x, r = ca.MX.sym("x", self.n), ca.MX.sym("r", self.m)
        return ca.Function(name, [x, r], [self._jac(x, r)], inames, onames)


@dataclass
class LeastSquaresResult:
    """x : the solution; r, J : the residual and Jacobian there; success, iterations,
    evaluations (distinct (r, J) evaluations); status : IPOPT's return status."""

    x: np.ndarray
    r: np.ndarray
    J: np.ndarray
    success: bool
    iterations: int
    evaluations: int
    status: str


def ipopt_least_squares(fun: Callable, x0, lbx, ubx, *, A=None, lbg=None, ubg=None,
                        tol: float = 1e-6, acceptable_tol: float = 1e-2,
                        max_iter: int = 40, max_seconds: float | None = None,
                        print_level: int = 0,
                        on_evaluation: Callable[[int, float], None] | None = None,
                        ) -> LeastSquaresResult:
    """Minimise ½‖r(x)‖² by IPOPT with the Gauss–Newton Hessian (see the module text).

    fun : x (n,) → (r (m,), J (m × n)); x0, lbx, ubx : start and bounds; A, lbg, ubg : linear
    constraints lbg ≤ A x ≤ ubg (optional). A non-finite residual makes IPOPT shorten its step.
    tol, acceptable_tol : IPOPT's (the optimality error, scaled); IPOPT also stops "acceptably"
    after 3 iterations whose objective changes by less than 1e-6 relative. A residual from a
    fixed-step simulation is smooth only down to its time grid's resolution, so tighter
    tolerances only spend line-search trials on rounding. max_seconds : IPOPT's wall-clock
    limit (it then returns its last iterate, not a success). on_evaluation : called with
    (the number of distinct evaluations so far, ½‖r‖² there) after each, e.g. for progress.
    """
    x0 = np.asarray(x0, float).ravel()
    n = len(x0)
    ev = _Evaluations(fun, on_evaluation=on_evaluation)
    r0, _ = ev(x0)
    if not np.all(np.isfinite(r0)):
        raise ValueError("the residual is not finite at the start")
    m = len(r0)
    R = _Residual(ev, n, m)
    x = ca.MX.sym("x", n)
    nlp = {"x": x, "f": 0.5 * ca.sumsqr(R(x))}
    args = dict(x0=x0, lbx=lbx, ubx=ubx)
    if A is not None:
        nlp["g"] = ca.mtimes(ca.DM(np.atleast_2d(A)), x)
        args.update(lbg=lbg, ubg=ubg)
    opts = {} if max_seconds is None else {"ipopt.max_wall_time": max(float(max_seconds), 1.0)}
    solver = ca.nlpsol("least_squares", "ipopt", nlp, {**opts,
        "ipopt.print_level": print_level, "print_time": False, "ipopt.sb": "yes",
        "ipopt.tol": tol, "ipopt.max_iter": max_iter, "ipopt.acceptable_tol": acceptable_tol,
        "ipopt.acceptable_iter": 3, "ipopt.acceptable_obj_change_tol": 1e-6,
        "show_eval_warnings": False,
    })
    sol = solver(**args)
    st = solver.stats()
    xs = np.array(sol["x"]).ravel()
    r, J = ev(xs)
    status = str(st["return_status"])
    ok = bool(st["success"]) or status == "Solved_To_Acceptable_Level"
    return LeastSquaresResult(xs, r, J, ok, int(st["iter_count"]), ev.count, status)
