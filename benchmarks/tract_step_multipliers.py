"""The coupled map's Floquet multipliers with the tract stepped by Crank–Nicolson (the thesis
scheme's tract step) and by the L-stable TR-BDF2 (γ = 2 − √2, the accurate scheme's), at the
same orbits: the evidence behind the accurate scheme's choice (see
:mod:`casvoice.engines.tract_step`). ``python benchmarks/tract_step_multipliers.py`` (about
half a minute).

Both use :class:`casvoice.continuation.coupled_orbits.CoupledSection`, which takes the tract
method as an argument; the glottis step, the level section and Newton are the same.
"""

import time

import numpy as np

import casvoice as cv
from casvoice.continuation.coupled_orbits import CoupledSection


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
    from casvoice.coupled_model import CoupledModel
    from casvoice.experiments.straight_tube import tube_set
    from casvoice.tract import expansion

    cases = (("feedback, oe", cv.get_preset("feedback")),
             ("set 2, 0.2143 m", CoupledModel(glottis=tube_set("set2").glottis,
                                              geometry=expansion(0.2143), feedback=True)))
    for label, model in cases:
        sim = cv.simulate(model, duration=0.4, scheme="accurate")
        d = sim.dW1[sim.t >= 0.2]
        level = 0.5 * (d.min() + d.max())
        for method in ("cn", "trbdf2"):
            sec = CoupledSection(model, level, rearm=0.5 * (level + d.min()),
                                 tract_method=method)
            s = sec.run_to_level(sim.final_state.z.copy()).s1
            t0 = time.perf_counter()
            s, m, res = orbit(sec, s)
            w = np.sort(np.abs(np.linalg.eigvals(m.jac)))[::-1]
            print(f"{label:16s} {method:7s} F0 {1 / m.period:9.3f} Hz  residual {res:.0e}  "
                  f"largest |λ| {np.round(w[:3], 5)}  |λ| > 0.9: {(w > 0.9).sum():3d}"
                  f"  > 0.99: {(w > 0.99).sum():3d}  ({time.perf_counter() - t0:.1f} s)",
                  flush=True)


if __name__ == "__main__":
    main()
