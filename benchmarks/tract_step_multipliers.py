"""The coupled map's multipliers with the tract stepped by Crank–Nicolson (the engines' step)
and by an L-stable TR-BDF2 (γ = 2 − √2), at the same orbits: the evidence behind the README
roadmap's proposal. ``python benchmarks/tract_step_multipliers.py`` (about a minute: the
TR-BDF2 tract is solved densely here, in NumPy, as an experiment; the engines' tract solves
are tridiagonal).

The semi-discrete tract behind (3.19) is ξ' = μ/ρ, M μ' = −Kξ − Rμ + b (CN is its trapezoidal
rule); TR-BDF2 takes a trapezoidal stage over γΔt and a BDF2 stage over the rest. The glottis
part of the step, the level section and Newton are those of
:mod:`casvoice.continuation.coupled_orbits`; the tract keeps the carried σ = μ + cξ.
"""

import time

import numpy as np
from scipy.linalg import lu_factor, lu_solve

import casvoice as cv
from casvoice import glottis as G
from casvoice.continuation.coupled_orbits import SCHEME, CoupledSection

GAMMA = 2 - np.sqrt(2)


class TRBDF2Section(CoupledSection):
    """The section map with a TR-BDF2 tract step (values and tangents alike)."""

    def __init__(self, model, level, dt=2e-5, rearm=None):
        super().__init__(model, level, dt, rearm)
        M, K, R = self.system.dense()
        n, rho, a0 = self.n, self.tract.rho, self.tract.a_inlet
        Mi = np.linalg.inv(M)
        Z = np.zeros((n, n))
        self.A = np.block([[Z, np.eye(n) / rho], [-Mi @ K, -Mi @ R]])  # y = (ξ, μ)
        self.b = np.concatenate([np.zeros(n), Mi[:, 0] * a0 / 2])[:, None]  # per unit v_o
        eye = np.eye(2 * n)
        self.w = (1 - GAMMA) / (2 - GAMMA)
        self.lu_tr = lu_factor(eye - GAMMA * dt / 2 * self.A)
        self.lu_bdf = lu_factor(eye - self.w * dt * self.A)

    def trstep(self, Y, v0, v1):
        """One TR-BDF2 step of columns Y = (ξ; μ), the load linear in v_o from v0 to v1."""
        g, h, A, b = GAMMA, self.dt, self.A, self.b
        vg = (1 - g) * v0 + g * v1
        Yg = lu_solve(self.lu_tr, Y + g * h / 2 * (A @ Y + b * v0 + b * vg))
        c1, c0 = 1 / (g * (2 - g)), (1 - g) ** 2 / (g * (2 - g))
        return lu_solve(self.lu_bdf, c1 * Yg - c0 * Y + self.w * h * b * v1)

    def step(self, z, V=None):
        ZL, gz, n, c = self.ZL, SCHEME.z.size, self.n, self.tract.c
        fn = self.glottis[G.OPEN if z[ZL["mode"]] > 0.5 else G.CLOSED]
        zg, crossed, Jg = fn(z, self.p)
        switched = bool(crossed.item())
        if switched:
            zg, _, Jg = self.switching(z, self.p)
        zg = zg.ravel()
        xi, mu = z[ZL["xi"]], z[ZL["sigma"]] - c * z[ZL["xi"]]
        v_old, v_new = z[ZL["v_o"]], zg[SCHEME.z["x"].start + G.V_O]
        Yn = self.trstep(np.concatenate([xi, mu])[:, None], v_old, v_new)[:, 0]
        z_next = np.empty(ZL.size)
        z_next[:gz] = zg
        z_next[ZL["xi"]] = Yn[:n]
        z_next[ZL["sigma"]] = Yn[n:] + c * Yn[:n]
        z_next[ZL["mu1_prev"]] = mu[0]
        z_next[ZL["t_prev"]] = z[ZL["t"]]
        if V is None:
            return z_next, None, switched
        Vg = Jg @ V
        Vxi = V[ZL["xi"]]
        Vmu = V[ZL["sigma"]] - c * Vxi
        VY = self.trstep(np.vstack([Vxi, Vmu]), V[ZL["v_o"]], Vg[SCHEME.z["x"].start + G.V_O])
        V_next = np.empty_like(V)
        V_next[:gz] = Vg
        V_next[ZL["xi"]] = VY[:n]
        V_next[ZL["sigma"]] = VY[n:] + c * VY[:n]
        V_next[ZL["mu1_prev"]] = Vmu[0]
        V_next[ZL["t_prev"]] = V[ZL["t"]]
        return z_next, V_next, switched


def orbit(sec, s, iters: int = 12):
    """Newton on the section map; returns (s, the last map, the residual)."""
    eye = np.eye(s.size)
    for _ in range(iters):
        m = sec.map(s)
        r = m.s1 - s
        res = np.linalg.norm(r) / np.linalg.norm(s)
        if res < 1e-11:
            break
        s = s - np.linalg.solve(m.jac - eye, r)
    return s, m, res


def main():
    from casvoice.coupled import CoupledModel
    from casvoice.experiments.straight_tube import tube_set
    from casvoice.tract import expansion

    cases = (("feedback, oe", cv.get_preset("feedback")),
             ("set 2, 0.2143 m", CoupledModel(glottis=tube_set("set2").glottis,
                                              geometry=expansion(0.2143), feedback=True)))
    for label, model in cases:
        sim = cv.simulate(model, duration=0.4, scheme="accurate")
        d = sim.dW1[sim.t >= 0.2]
        level = 0.5 * (d.min() + d.max())
        for cls in (CoupledSection, TRBDF2Section):
            sec = cls(model, level, rearm=0.5 * (level + d.min()))
            s, _, _, _, _ = sec.run_to_level(sim.final_state.z.copy())
            t0 = time.perf_counter()
            s, m, res = orbit(sec, s)
            w = np.sort(np.abs(np.linalg.eigvals(m.jac)))[::-1]
            print(f"{label:16s} {cls.__name__:15s} F0 {1 / m.period:9.3f} Hz  residual "
                  f"{res:.0e}  largest |λ| {np.round(w[:3], 5)}  |λ| > 0.9: {(w > 0.9).sum():3d}"
                  f"  > 0.99: {(w > 0.99).sum():3d}  ({time.perf_counter() - t0:.1f} s)",
                  flush=True)


if __name__ == "__main__":
    main()
