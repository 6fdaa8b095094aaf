"""The coupled accurate step across a switch of the glottis, split at the switch.

Why (``benchmarks/section_dependence.py``; docs/continuation.md, "The switches after all"):
the coupled step takes the tract over the whole step with v_o linear from its start to its
end. On closing without a chink v_o jumps to 0 at the switch (the reset of (2.12); ~15 m/s
on set 2), so the tract receives a ramp where there is a jump: an O(Δt) error whose sign
turns as the switch moves through the step. Where the closing crosses a grid point the map
jumps, and between such points its slope, and with it every multiplier, carries a bias that
does not shrink with Δt and depends on where the Poincaré section lies (|λ1| over three
sections: 2.8e-3 apart at 1e-5 s, 2.9e-3 at 5e-6 s).

The split step, on a step whose guard changes sign at τ (located as in
:func:`casvoice.engines.accurate.switch_point`): the glottis as the engine's switching step
takes it (to τ in its old mode, then the rest in the new one, p_c extrapolated as in every
step: :func:`~casvoice.engines.accurate.finish_step`), and the tract in two parts, to τ with
v_o linear up to its value there (before the reset), then on with v_o from its value after
the reset to the step's end.

Measured (``benchmarks/section_dependence.py`` and ``tests/test_switch_step.py``; set 2 at
0.24 m, three sections):

* the spread of |λ1| over the sections: 3.9e-4 at 1e-5 s and 2.9e-4 at 5e-6 s, against
  2.8e-3 and 2.9e-3 with the engine's step; the period's 2.3e-8 and 9.5e-9 s, against 3.0e-7
  and 1.4e-7 s;
* where the closing crosses a grid point the map no longer jumps (3.3e-7 s in the period
  with the engine's step); its slope in the tube length changes there by 13 %, likely
  because TR-BDF2 steps of length τ and Δt − τ do not respond to the flow's jump as the flow
  would where Δt does not resolve the tract's highest modes (ωΔt ~ 3 on N = 100), so that
  the sensitivity to the switch's time differs on the two sides of a grid point.

A variant that also takes p_c on closing from the tract instead of extrapolating it (the
benchmark's prototype) moves |λ1| less with the section (5e-5 at 1e-5 s) but makes the map
jump by O(Δt²) at every switch's crossing of the grid (9e-9 s), which the continuation's
location and branch switching do not tolerate: not kept.

Not a fix everywhere: on set 1's period-2 orbit at 875 Pa, whose contact is a few µm deep,
the torus located with it moves by 1.9 mm with the section (0.5 mm with the engine's step),
docs/continuation.md. The orbit map (:class:`casvoice.continuation.coupled_orbits.
CoupledSection`, ``switching="split"``) steps with it where asked, to compare; the compiled
engine does not.
"""

from __future__ import annotations

import casadi as ca

from .. import glottis as G
from ..layout import Layout
from ..tract.fem import TractArrays
from ..tract.steps import get_tract_method
from . import accurate
from .coupled import P_LAYOUT, state_layout

SCHEME = accurate.ACCURATE

#: The shortest part of a step (as a fraction of Δt) that the tract is stepped over: a
#: general step of length h solves with c = 2ρ/(γh), whose rounding grows like 1/h.
SHORTEST_PART = 1e-6


def tract_arrays(q, QL: Layout) -> TractArrays:
    """The tract's arrays from the compiled step's input vector ``q`` (layout ``QL``,
    :func:`~casvoice.engines.tract_step.tract_layout`)."""
    return TractArrays(q[QL["m2_diag"]] / 2, q[QL["m2_off"]] / 2, q[QL["k_diag"]],
                       q[QL["k_off"]], q[QL["r_diag"]], q[QL["a_inlet"]], q[QL["rho"]],
                       q[QL["ds_last"]])


def split_switch_step(z, ps, q, n: int, method: str, QL: Layout, *, from_open: bool,
                      leaky: bool):
    """The split switching step on SX symbols: ``z`` the coupled carried state
    (:func:`~casvoice.engines.coupled.state_layout`), ``ps`` in
    :data:`~casvoice.engines.coupled.P_LAYOUT`, ``q`` the tract's input (layout ``QL``);
    built for one case, Python constants: the mode before the switch (``from_open``) and
    whether the glottis has a chink (``leaky``, A_chink > 0: v_o goes on through a closing).
    Returns ``(z_next, tau)``: the carried state after the step and the switch's time from
    the step's start (s). Only meaningful where the step's guard changes sign."""
    ZL = state_layout(SCHEME, n)
    P, dt = G.unpack(ps[P_LAYOUT["params"]]), ps[P_LAYOUT["dt"]]
    gain = ps[P_LAYOUT["pc_gain"]]
    c = 2 * P.rho / dt
    xi, sigma = z[ZL["xi"]], z[ZL["sigma"]]
    mu = sigma - c * xi
    p_c = SCHEME.coupled_pc(gain, mu[0], z, ZL)
    zg = z[: SCHEME.z.size]
    x = zg[SCHEME.z["x"]]
    old_mode = G.OPEN if from_open else G.CLOSED
    new_mode = G.CLOSED if from_open else G.OPEN
    x_full = accurate.imex_step(x, old_mode, dt, p_c, P)
    tau, x_sw = accurate.switch_point(x, x_full, old_mode, P, dt, p_c)
    v_sw = x_sw[G.V_O]
    # v_o after the switch: it stops on closing without a chink, and goes on otherwise
    stops = from_open and not leaky
    v_after = 0 if stops else v_sw
    x_after = ca.vertcat(x_sw[:8], v_after)

    step = get_tract_method(method).step
    arrays = tract_arrays(q, QL)
    rest = dt - tau
    shortest = SHORTEST_PART * dt

    def part(xi0, mu0, v0, v1, h):
        """The tract over h ≥ 0, or unchanged where h is below the shortest part."""
        xi1, mu1 = step(xi0, mu0, v0, v1, ca.fmax(h, shortest), arrays)
        keep = h > shortest
        return ca.if_else(keep, xi1, xi0), ca.if_else(keep, mu1, mu0)

    xi_a, mu_a = part(xi, mu, z[ZL["v_o"]], v_sw, tau)
    # the glottis' rest in the new mode, p_c extrapolated as in every step (as the engine's
    # switching step, :func:`~casvoice.engines.accurate.finish_step`); then the tract from
    # v_o after the switch to the glottis' v_o at the step's end
    x_next = accurate.imex_step(x_after, new_mode, rest, p_c, P, t0=tau)
    xi_n, mu_n = part(xi_a, mu_a, v_after, x_next[G.V_O], rest)
    t_next = zg[SCHEME.z["t"]] + dt
    carry = SCHEME.coupled_carry_next(mu[0], z, ZL)  # this step's (μ_1, t), as every step's
    z_next = ca.vertcat(x_next, t_next, new_mode, xi_n, mu_n + c * xi_n, *carry)
    return z_next, tau
