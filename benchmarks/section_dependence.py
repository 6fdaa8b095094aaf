"""How much a coupled orbit's period and Floquet multipliers depend on where its Poincaré
section lies, and what removes that dependence (issue 19, items 3 and 4).

For a flow the maps of two sections are conjugate, so their multipliers are equal and the
period is one. A discretised map keeps this only as far as its error is a smooth function of
where the steps fall: an error of O(Δt) in a step, taken where a switch falls inside it,
changes by O(Δt) as the switch moves by one step, so that its derivative, and with it the
multipliers, are off by an amount that does *not* shrink with Δt.

The coupled accurate step has two such errors at a switch of the glottis:

* the tract steps over the whole step with v_o linear from the step's start to its end. On
  closing, v_o falls from ~15 m/s to 0 inside the step (the reset of (2.12) without a chink),
  so the tract sees a ramp where there is a jump: an O(Δt) error in the flow it receives;
* the glottis takes the supraglottal pressure p_c extrapolated from the two last step ends,
  across the pressure's fast response to that jump.

This script measures both on one orbit, at several sections (levels of ΔW1 between the
orbit's extremes) and steps, for three switching steps:

* ``ramp``: the coupled map of :class:`~casvoice.continuation.coupled_orbits.CoupledSection`
  as the engine steps (multipliers by its AD monodromy);
* ``split``: the same map with ``switching="split"`` (:mod:`casvoice.engines.switch_step`:
  the tract split at the switch, the glottis as the engine takes it; AD monodromy);
* ``split+p_c``: a prototype (:class:`SplitSwitchSection`, here only): on a step with a switch at
  τ, the tract steps to τ with v_o up to its value there, then on with v_o from its value
  after the reset; on closing (v_o = 0 after it, whatever the glottis does) the tract's rest
  comes first and the glottis' rest takes p_c linear between the tract's values at τ and at
  the step's end; the step after a switch holds p_c (no extrapolation across the switch).
  Its multipliers come from central differences of its map (it has no AD tangent yet).

``python benchmarks/section_dependence.py`` (set 2 at 0.24 m, Δt = 2e-5, 1e-5, 5e-6 s; about
a minute); ``--quick`` for Δt = 1e-5 s alone; ``--scan`` adds one state's map on tubes
10 µm apart, which shows the built map's jump where the closing switch crosses a grid
point; ``--glottis`` adds the glottis alone on level sections, the control: there the
spread falls with Δt (its switches are located and its step has no second subsystem).
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from casvoice import glottis as G
from casvoice.continuation.coupled_orbits import SCHEME, CoupledSection, coupled_orbit
from casvoice.continuation.sections import Step, sorted_multipliers
from casvoice.engines import accurate
from casvoice.engines.coupled import P_LAYOUT, state_layout
from casvoice.tract.steps import get_tract_method

_FUNCTIONS: dict = {}


def _switch_functions(n: int):
    """(switch, closed_rest): the located switch of the coupled glottis step (τ from the
    step's start, s, and the state there before the reset), and the glottis' closed rest of
    the step from τ with p_c linear between two given values (Pa)."""
    if n in _FUNCTIONS:
        return _FUNCTIONS[n]
    ZL = state_layout(SCHEME, n)
    z, ps = ca.SX.sym("z", ZL.size), ca.SX.sym("p", P_LAYOUT.size)
    P, dt = G.unpack(ps[P_LAYOUT["params"]]), ps[P_LAYOUT["dt"]]
    mu1 = z[ZL["sigma"]][0] - 2 * P.rho / dt * z[ZL["xi"]][0]
    p_c = SCHEME.coupled_pc(ps[P_LAYOUT["pc_gain"]], mu1, z, ZL)
    zg = z[: SCHEME.z.size]
    x_full, _ = accurate.full_step(zg, P, dt, p_c)
    tau, x_sw = accurate.switch_point(zg[SCHEME.z["x"]], x_full, zg[SCHEME.z["mode"]], P, dt,
                                      p_c)
    switch = ca.Function("switch", [z, ps], [tau, x_sw])
    x, t_sw, mu_a, mu_b = (ca.SX.sym(k, d) for k, d in (("x", 9), ("tau", 1), ("mu_a", 1),
                                                         ("mu_b", 1)))
    gain = ps[P_LAYOUT["pc_gain"]]

    def pc_rest(t):
        return gain * (mu_a + (mu_b - mu_a) * (t - t_sw) / (dt - t_sw))

    rest = ca.Function("closed_rest", [x, t_sw, mu_a, mu_b, ps],
                       [accurate.imex_step(x, G.CLOSED, dt - t_sw, pc_rest, P, t0=t_sw)])
    _FUNCTIONS[n] = (switch, rest)
    return _FUNCTIONS[n]


class SplitSwitchSection(CoupledSection):
    """The coupled map with the candidate switching step (values only; see the module)."""

    def step(self, z, jacobian: bool = False) -> Step:
        st = super().step(z, False)
        if not st.switched:
            return st
        ZL, dt, c = self.ZL, self.dt, self.tract.c
        switch, closed_rest = _switch_functions(self.n)
        tau, x_sw = switch(z, self.p)
        tau, x_sw = float(tau), np.asarray(x_sw).ravel()
        zn = st.z.copy()
        closing = zn[ZL["mode"]] < 0.5 and not G.is_leaky(self.params)
        step = get_tract_method(SCHEME.tract_method).step
        arrays = self.system.arrays
        xi, mu = z[ZL["xi"]].copy(), z[ZL["sigma"]] - c * z[ZL["xi"]]
        tiny = 1e-9 * dt
        if tau > tiny:
            xi, mu = step(xi, mu, z[ZL["v_o"]], x_sw[G.V_O], tau, arrays)
        mu_tau = mu[0]
        v_after = 0.0 if closing else x_sw[G.V_O]
        if dt - tau > tiny:
            xi, mu = step(xi, mu, v_after, zn[ZL["v_o"]], dt - tau, arrays)
            if closing:
                x_reset = x_sw.copy()
                x_reset[G.V_O] = 0.0
                zn[ZL["x"]] = np.asarray(closed_rest(x_reset, tau, mu_tau, mu[0],
                                                     self.p)).ravel()
        zn[ZL["xi"]], zn[ZL["sigma"]] = xi, mu + c * xi
        # the next step holds p_c: its previous point is its own, an earlier time
        zn[ZL["mu1_prev"]], zn[ZL["t_prev"]] = mu[0], z[ZL["t"]] + dt - 1.0
        if closing:  # v_o at the step's start and just before the reset (m/s), τ/Δt
            self.closing_jump = (z[ZL["v_o"]], x_sw[G.V_O], tau / dt)
        return Step(zn, True)


def _central_jacobian(f, s, h: float = 1e-7) -> np.ndarray:
    J = np.empty((s.size, s.size))
    floor = 1e-3 * np.linalg.norm(s) / np.sqrt(s.size)
    for i in range(s.size):
        d = h * max(abs(s[i]), floor)
        e = np.zeros(s.size)
        e[i] = d
        J[:, i] = (f(s + e) - f(s - e)) / (2 * d)
    return J


def split_orbit(model, dt: float, level: float, built) -> tuple:
    """(period, multipliers, closing jump, relative residual) of the candidate's orbit on
    ``level``, by Newton from the built map's orbit ``built``: its monodromy as the Newton
    matrix (the candidate's map differs by a step's error, so the iteration converges
    linearly), after 20 steps the candidate's own by central differences."""
    sec = SplitSwitchSection(model, level, dt, rearm=built.section.rearm)
    sec.closing_jump = (np.nan, np.nan, np.nan)

    def f(s):
        return sec.run_to_level(sec.carried(s)).s1

    eye = np.eye(built.s0.size)
    s, A = built.s0.copy(), built.monodromy - eye
    best = (np.inf, s)
    for it in range(40):
        r = f(s) - s
        res = np.linalg.norm(r) / np.linalg.norm(s)
        best = min(best, (res, s.copy()), key=lambda b: b[0])
        if res < 1e-12:
            break
        if it == 20:  # slow: the candidate's own matrix, once
            A = _central_jacobian(f, s) - eye
        s = s - np.linalg.solve(A, r)
    # where one of the candidate's own small jumps lies near the orbit, the residual stops
    # above 1e-12: the best point is kept and its residual reported
    res, s = best
    period = sec.run_to_level(sec.carried(s)).period
    return period, sorted_multipliers(_central_jacobian(f, s)), sec.closing_jump, res


def coupled_table(case: str, length: float, dts, fractions) -> None:
    from casvoice.experiments.straight_tube import tube_model

    model = tube_model(length, case)
    first = coupled_orbit(model, dt=dts[0])
    low, high = first.min_dW1, 2 * first.level - first.min_dW1
    levels = [low + f * (high - low) for f in fractions]
    print(f"{case} at {length:g} m: levels {', '.join(f'{L * 1e3:.4f}' for L in levels)} mm "
          f"(fractions {fractions} of the range of ΔW1)")
    for dt in dts:
        t0 = time.perf_counter()
        built = [coupled_orbit(model, dt=dt, level=L) for L in levels]
        split = [split_orbit(model, dt, L, b) for L, b in zip(levels, built, strict=True)]
        package = [coupled_orbit(model, dt=dt, level=L, switching="split") for L in levels]
        rows = (("ramp", [b.period for b in built], [abs(b.multipliers[0]) for b in built],
                 max(b.residual for b in built)),
                ("split", [b.period for b in package], [abs(b.multipliers[0]) for b in package],
                 max(b.residual for b in package)),
                ("split+p_c", [s[0] for s in split], [abs(s[1][0]) for s in split],
                 max(s[3] for s in split)))
        print(f"  dt = {dt:g} s  ({time.perf_counter() - t0:.0f} s; on closing v_o falls from "
              f"{split[0][2][1]:.2f} m/s to 0 inside the step)")
        for name, periods, lam, res in rows:
            print(f"    {name:10s} T = {' '.join(f'{p * 1e3:.8f}' for p in periods)} ms, "
                  f"spread {np.ptp(periods):.2e} s;  |λ1| = "
                  f"{' '.join(f'{v:.5f}' for v in lam)}, spread {np.ptp(lam):.1e} "
                  f"(residual ≤ {res:.0e})")


def jump_scan(case: str, length: float, dt: float, span: float = 8e-3,
              spacing: float = 1e-5) -> None:
    """The three maps at one state (the built map's orbit at ``length``), on tubes ``span`` m
    longer in steps of ``spacing`` m: the switches move across the time grid, and where the
    map is discontinuous its period jumps. Prints the largest jumps of each (the second
    differences in the length, against their median) and where the closing step's τ wraps
    from the end of a step to the start of the next."""
    from casvoice.experiments.straight_tube import tube_model

    orbit = coupled_orbit(tube_model(length, case), dt=dt)
    lengths = length + np.arange(0.0, span, spacing)
    periods, taus = {"ramp": [], "split": [], "split+p_c": []}, []
    for ell in lengths:
        model = tube_model(ell, case)
        for name, cls, kw in (("ramp", CoupledSection, {}),
                              ("split", CoupledSection, {"switching": "split"}),
                              ("split+p_c", SplitSwitchSection, {})):
            sec = cls(model, orbit.level, dt, rearm=orbit.section.rearm, **kw)
            sec.closing_jump = (np.nan,) * 3
            periods[name].append(sec.run_to_level(sec.carried(orbit.s0)).period)
        taus.append(sec.closing_jump[2])
    wraps = lengths[1:][np.abs(np.diff(taus)) > 0.5]
    print(f"{case}, one state mapped on tubes {length:g} to {lengths[-1]:g} m, dt = {dt:g} s: "
          f"the closing switch crosses a grid point at {', '.join(f'{w:.5f}' for w in wraps)} m")
    for name, T in periods.items():
        d2 = np.diff(np.asarray(T), 2)
        top = np.argsort(-np.abs(d2))[:4]
        jumps = ", ".join(f"{abs(d2[i]):.1e} s at {lengths[i + 1]:.5f} m" for i in sorted(top))
        print(f"    {name:10s} period's second differences: median {np.median(np.abs(d2)):.1e} s;"
              f" largest {jumps}")


def glottis_table(dts, fractions) -> None:
    import casvoice as cv
    from casvoice.continuation.level_section import level_map, start_on_level
    from casvoice.continuation.sections import find_orbit

    params = cv.get_preset("glottis").parameters
    print("glottis alone (preset 'glottis'), level sections:")
    for dt in dts:
        x, mid = start_on_level(params, dt=dt)
        lam, periods = [], []
        for f in fractions:
            level = mid * (2 * f - 0.2)  # 0.6, 1.0, 1.4 of the mid-range

            def fn(x, level=level, dt=dt):
                m = level_map(x, params, level, dt)
                return m.x1, m.jac_x, m

            guess = level_map(level_map(x, params, mid, dt).x1, params, level, dt).x1
            fix = find_orbit(fn, guess, tol=1e-12, max_iter=20, strict=False)
            lam.append(abs(fix.multipliers[0]))
            periods.append(fix.value.period)
        print(f"  dt = {dt:g} s  T spread {np.ptp(periods):.2e} s;  |λ1| = "
              f"{' '.join(f'{v:.6f}' for v in lam)}, spread {np.ptp(lam):.1e}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="set2", help="straight-tube set (default set2)")
    ap.add_argument("--length", type=float, default=0.24, help="tube length, m (0.24)")
    ap.add_argument("--quick", action="store_true", help="dt = 1e-5 s only")
    ap.add_argument("--glottis", action="store_true", help="add the glottis alone")
    ap.add_argument("--scan", action="store_true",
                    help="add the maps of one state on 800 tubes 10 µm apart (dt = 1e-5 s)")
    args = ap.parse_args()
    dts = (1e-5,) if args.quick else (2e-5, 1e-5, 5e-6)
    fractions = (0.4, 0.6, 0.8)
    coupled_table(args.case, args.length, dts, fractions)
    if args.scan:
        jump_scan(args.case, args.length, 1e-5)
    if args.glottis:
        glottis_table(dts if args.quick else dts + (2.5e-6,), fractions)


if __name__ == "__main__":
    main()
