"""An accurate fixed-step engine: third-order IMEX Runge–Kutta with the switch located
inside the step.

* Time stepping: the additive Runge–Kutta scheme ARS(4,4,3) of Ascher, Ruuth & Spiteri
  (1997), explicit for the mechanics and the flow's source term, implicit (L-stable) for
  the flow's linear loss (C_g/ΔW1³ + C_VT) v_o of (2.12). That loss rate reaches ~1e5 1/s
  as ΔW1 → ε, beyond the stability limit of an explicit method at Δt = 2e-5 s. The implicit
  stage equations are scalar and linear in v_o, so they are solved in closed form.
* Switching: a full step is taken in the current mode; if the guard ΔW1 − ε changed sign,
  the crossing time τ is found by Illinois (modified regula falsi) iterations on the guard
  evaluated at the end of sub-steps of length τ from the step's start, to a tolerance
  independent of Δt; then the reset (v_o := 0 on closing) and the rest of the step, Δt − τ,
  in the new mode. The mode is a state, the step is one SX expression.

Carried state ``z``: ``(x[9], t, mode)``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import glottis as G
from .thesis import Y_NAMES, _safe  # noqa: F401  (Y_NAMES: same output layout)

NZ = G.N_STATE + 2

# ARS(4,4,3) tableaux (explicit AE, implicit AI; both stiffly accurate, same c).
AE = np.array(
    [[0, 0, 0, 0, 0],
     [1 / 2, 0, 0, 0, 0],
     [11 / 18, 1 / 18, 0, 0, 0],
     [5 / 6, -5 / 6, 1 / 2, 0, 0],
     [1 / 4, 7 / 4, 3 / 4, -7 / 4, 0]]
)  # fmt: skip
AI = np.array(
    [[0, 0, 0, 0, 0],
     [0, 1 / 2, 0, 0, 0],
     [0, 1 / 6, 1 / 2, 0, 0],
     [0, -1 / 2, 1 / 2, 1 / 2, 0],
     [0, 3 / 2, -3 / 2, 1 / 2, 1 / 2]]
)  # fmt: skip

ROOT_ITERATIONS = 8


def imex_step(x, mode, h, p_c, P):
    """One ARS(4,4,3) step of length h in a fixed mode. Returns the new 9-state."""
    open_ = mode > 0.5

    def f_explicit(X):
        F = G.load_force(X, mode, p_c, P)
        mech = G.mechanics_rhs(X, F, P)
        return ca.vertcat(mech, ca.if_else(open_, G.flow_source(X[8], P), 0))

    def loss_rate(X):
        return ca.if_else(open_, G.flow_loss_rate(G.openings(X, P)[0], P), 0)

    fE, fI = [], []  # stage values of the explicit field and of the implicit (loss) term
    X = x
    for i in range(AE.shape[0]):
        acc = x
        for j in range(i):
            if AE[i, j]:
                acc = acc + h * AE[i, j] * fE[j]
            if AI[i, j]:
                acc = acc + h * AI[i, j] * ca.vertcat(ca.DM.zeros(8), fI[j])
        # implicit stage: v_i (1 + h a_ii λ(ΔW1_i)) = acc_v, with ΔW1_i from the explicit part
        lam = loss_rate(acc)
        v_i = acc[8] / (1 + h * AI[i, i] * lam)
        X = ca.vertcat(acc[:8], v_i)
        fE.append(f_explicit(X))
        fI.append(-lam * v_i)
    return X  # stiffly accurate: the last stage is the step's result


def build_step(P, dt, p_c=0.0, iterations: int = ROOT_ITERATIONS):
    """SX expressions of one accurate step; returns ``(z_sym, z_next, y)``."""
    n = G.N_STATE
    z = ca.SX.sym("z", NZ)
    x, t, mode = z[:n], z[n], z[n + 1]

    x_full = imex_step(x, mode, dt, p_c, P)
    g0 = G.guard(x, P)
    g1 = G.guard(x_full, P)
    crossing = ca.if_else(mode > 0.5, g1 <= 0, g1 > 0)

    # Illinois iterations on τ ∈ [0, dt]; the bracket stays valid (and NaN-free) even when
    # no crossing happened, since then the result is discarded.
    ta, ga, tb, gb = 0, g0, dt, g1
    side = 0
    for _ in range(iterations):
        tc = (ta * gb - tb * ga) / _safe(gb - ga)
        tc = ca.fmin(ca.fmax(tc, 0), dt)
        gc = G.guard(imex_step(x, mode, tc, p_c, P), P)
        same_as_a = gc * ga > 0
        # Illinois: halve the retained end's value when the same end is kept twice in a row.
        ga_new = ca.if_else(same_as_a, gc, ca.if_else(side < 0, ga * 0.5, ga))
        gb_new = ca.if_else(same_as_a, ca.if_else(side > 0, gb * 0.5, gb), gc)
        ta, tb = ca.if_else(same_as_a, tc, ta), ca.if_else(same_as_a, tb, tc)
        side = ca.if_else(same_as_a, 1, -1)
        ga, gb = ga_new, gb_new
    tau = (ta * gb - tb * ga) / _safe(gb - ga)
    tau = ca.fmin(ca.fmax(tau, 0), dt)

    x_sw = imex_step(x, mode, tau, p_c, P)
    new_mode = 1 - mode
    # Reset: the flow stops on closing; on opening it starts from rest (it was zero).
    x_sw = ca.vertcat(x_sw[:8], ca.if_else(new_mode > 0.5, x_sw[8], 0))
    x_after = imex_step(x_sw, new_mode, dt - tau, p_c, P)

    x_next = ca.if_else(crossing, x_after, x_full)
    mode_next = ca.if_else(crossing, new_mode, mode)
    t_next = t + dt
    z_next = ca.vertcat(x_next, t_next, mode_next)
    ddW1 = G.openings(x_next, P)[0] - G.openings(x, P)[0]
    y = ca.vertcat(t_next, x_next, mode_next, ddW1, ca.if_else(crossing, t + tau, -1))
    return z, z_next, y


def initial_z(x0, t0: float, mode0: float):
    return np.concatenate([x0, [t0, mode0]])
