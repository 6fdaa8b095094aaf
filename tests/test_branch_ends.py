"""The physical ends of a branch of orbits (issue 19 item 4): "hopf", where the oscillation's
amplitude goes to zero, against the Hopf point of the steady state found from the
linearisation's eigenvalues; the section's margin; and the exit status of a stop that keeps
its points."""

import json
import math

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from casvoice import glottis as G
from casvoice.cli import main
from casvoice.continuation.ends import HOPF_AMPLITUDE, HopfWatch, margin
from casvoice.continuation.level_section import continue_level_orbits
from casvoice.parameters import GlottisParameters


def _steady_state_hopf(params: GlottisParameters):
    """The Hopf point in p_sub of the glottis' steady state (open, no contact): the
    equilibrium of the continuous flow (2.1) + (2.12) by Newton, and the p_sub where the
    real part of its linearisation's leading eigenvalue pair crosses zero. Returns (p_sub
    in Pa, the critical pair's frequency Im λ/2π in Hz). Independent of the orbits, the
    sections, the time steps and the continuation."""
    names = GlottisParameters.names()
    x, p = ca.SX.sym("x", 9), ca.SX.sym("p", len(names))
    P = G.unpack(p)
    dW1, _ = G.openings(x, P)
    v = x[G.V_O]
    rhs = ca.vertcat(G.mechanics_rhs(x, G.load_force(x, G.OPEN, 0.0, P), P),
                     G.flow_source(v, P) - G.flow_loss_rate(dW1, P) * v)
    f = ca.Function("f", [x, p], [rhs, ca.jacobian(rhs, x)])
    guess = {"x": np.r_[np.zeros(8), 1.0]}

    def leading(p_sub):
        pv, xx = params.with_(p_sub=p_sub).vector(), guess["x"].copy()
        for _ in range(60):
            r, J = (np.array(a) for a in f(xx, pv))
            dx = np.linalg.solve(J, r.ravel())
            xx -= dx
            if np.max(np.abs(dx)) < 1e-15:
                break
        guess["x"] = xx
        lam = np.linalg.eigvals(np.array(f(xx, pv)[1]))
        return lam[np.argmax(lam.real)]

    p_h = brentq(lambda ps: leading(ps).real, 100.0, 150.0, xtol=1e-9)
    return p_h, abs(leading(p_h).imag) / (2 * math.pi)


@pytest.fixture(scope="module")
def hopf_branch():
    return continue_level_orbits("p_sub", 145.0, 100.0)


def test_the_glottis_branch_ends_at_the_hopf_point_of_its_steady_state(hopf_branch):
    """Down in p_sub the reference glottis' oscillation shrinks onto its steady state: the
    branch ends "hopf" where the eigenvalues of the steady state's linearisation cross the
    imaginary axis (129.478 Pa), to 1e-6 (the estimate from the orbits' amplitudes, the
    map's Δt = 2e-5 s against the continuous flow; measured 6e-8), and the last orbit's F0
    is the critical pair's frequency to 1e-4 (measured 1e-6)."""
    br, _ = hopf_branch
    p_h, f_h = _steady_state_hopf(GlottisParameters())
    assert br.stopped == "hopf" and "Hopf" in br.message, br.message
    assert br.end_mu == pytest.approx(p_h, rel=1e-6)
    assert br.points[-1].mu > br.end_mu and br.points[-1].mu - br.end_mu < 0.02 * p_h
    assert br.points[-1].orbit.f0_hz == pytest.approx(f_h, rel=1e-4)


def test_the_command_names_the_hopf_end_and_exits_0(capsys):
    """A branch that ends at a Hopf point is complete: exit 0, ``stopped: hopf`` with its
    message, no line on stderr."""
    code = main(["continue", "--from", "145", "--to", "100", "--json"])
    captured = capsys.readouterr()
    res = json.loads(captured.out)
    assert code == 0 and res["stopped"] == "hopf" and captured.err == ""
    assert "Hopf point" in res["message"] and "129.4" in res["message"]


def test_the_hopf_estimate_of_a_square_root_amplitude():
    """A = √(c (μ − μ_H)), the normal form's amplitude: μ_H from any two points exactly;
    the end is declared only below HOPF_AMPLITUDE of the largest amplitude, shrinking
    monotonically towards a zero within three steps ahead."""
    mu_h, c = 1.3, 4e-6
    watch = HopfWatch("mu")
    mus = [2.0, 1.8, 1.6, 1.5, 1.42, 1.37, 1.33, 1.31, 1.3035, 1.3012, 1.30025, 1.30011]
    ends = []
    for mu in mus:
        watch.add(mu, math.sqrt(c * (mu - mu_h)))
        ends.append(watch.end())
        assert watch.estimate() is None or watch.estimate() == pytest.approx(mu_h, abs=1e-12)
    small = [math.sqrt((mu - mu_h) / (mus[0] - mu_h)) < HOPF_AMPLITUDE for mu in mus]
    assert sum(small) == 2 and [e is not None for e in ends] == small
    assert "mu ≈ 1.3" in ends[-1] and "Hopf point" in ends[-1]
    turned = HopfWatch()
    for mu in (2.0, 1.5, 1.4, 1.33, 1.35):  # the parameter turned back: no Hopf end
        turned.add(mu, math.sqrt(c * (mu - mu_h)) if mu < 1.34 else 1e-5)
    assert turned.end() is None
    curved = HopfWatch()  # A² still curving (its slope halves each step): not yet the end
    for k in range(13):
        curved.add(2.0 - 0.1 * k, 1e-4 * math.sqrt(0.5**k))
    assert curved.history[-1][1] < HOPF_AMPLITUDE * curved.history[0][1]  # small enough
    assert curved.end() is None


def test_the_section_margin():
    """The level's distance from the orbit's extremes (and the re-arm's from its
    minimum) over the orbit's range; negative off the orbit."""
    assert margin(1.0, 3.0, 2.0) == pytest.approx(0.5)
    assert margin(1.0, 3.0, 2.8) == pytest.approx(0.1)
    assert margin(1.0, 3.0, 2.0, rearm=1.2) == pytest.approx(0.1)
    assert margin(1.0, 3.0, 3.5) < 0 and margin(1.0, 1.0, 1.0) == -math.inf


def test_a_resume_whose_stored_point_cannot_be_evaluated_exits_3(capsys, tmp_path):
    """A branch file whose point to go on from cannot be evaluated (here: a state made NaN,
    as a file damaged by hand would hold): the rerun keeps and prints the stored points, names the stop and exits 3
    (a stop with points kept, not a usage error: it was 2)."""
    out = tmp_path / "b.jsonl"
    argv = ["continue", "--from", "320", "--to", "260", "--out", str(out), "--json"]
    assert main([*argv, "--max-steps", "2"]) == 3
    first = json.loads(capsys.readouterr().out)
    lines = out.read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    last = max(i for i, r in enumerate(rows) if r.get("restart"))
    rows[last]["restart"]["x"] = [math.nan] * 9
    rows = [r for r in rows if r.get("record") != "stop"]
    out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    code = main(argv)
    captured = capsys.readouterr()
    res = json.loads(captured.out)
    assert code == 3 and res["stopped"] == "error" and "kept" in captured.err
    assert len(res["points"]) == len(first["points"]) == res["resumed"]


def test_a_coupled_branch_whose_new_section_fails_keeps_its_points(capsys, monkeypatch,
                                                                  tmp_path):
    """The coupled branch's orbit lost below 0.2392 m (the map made to raise there, as it
    does where an oscillation stops crossing its level): the branch stops where the
    corrector fails, moves to a new section through its last orbit, and that section's map
    fails too. The points found are printed and kept and the command exits 3 (it was 2, the
    new section's first map outside any handler)."""
    from casvoice.continuation import coupled_branch as CB
    from casvoice.errors import LevelLostError

    plain = CB.CoupledFamily.map_fn

    def map_fn(self, s, mu):
        if mu < 0.2392 or self.relevels:
            raise LevelLostError("ΔW1 did not fall below and rise through the level (test)")
        return plain(self, s, mu)

    monkeypatch.setattr(CB.CoupledFamily, "map_fn", map_fn)
    out = tmp_path / "t.jsonl"
    code = main(["continue", "--case", "set2", "--from", "0.24", "--to", "0.235", "--out",
                 str(out), "--json"])
    captured = capsys.readouterr()
    res = json.loads(captured.out)
    assert code == 3 and res["stopped"] == "ds_min" and "kept" in captured.err
    assert len(res["points"]) >= 2 and min(p["value"] for p in res["points"]) >= 0.2392
    stored = [json.loads(line) for line in out.read_text().splitlines()[1:]]
    assert len([r for r in stored if r["record"] == "point"]) == len(res["points"])


def test_a_branch_resumed_where_its_section_moved_goes_on_as_the_unbroken_one(capsys,
                                                                               tmp_path):
    """The glottis' branch towards its Hopf point moves its section once (near 129.5 Pa).
    Stopped by --max-steps at the point where it moved, and one step before, and rerun:
    the resumed branch has the unbroken one's points and end (its Hopf test sees the stored
    points' amplitudes)."""
    def run(path, *extra):
        code = main(["continue", "--from", "145", "--to", "100", "--out", str(path),
                     "--json", *extra])
        return code, json.loads(capsys.readouterr().out)

    code, whole = run(tmp_path / "whole.jsonl")
    assert code == 0 and whole["stopped"] == "hopf" and "section moved" in whole["message"]
    stored = [json.loads(line) for line in (tmp_path / "whole.jsonl").read_text().splitlines()]
    levels = [(r["restart"]["steps"] + r["restart"].get("steps_before", 0),
               r["restart"]["level"]) for r in stored
              if r.get("record") == "point" and r.get("restart")]
    moved = next(s for (s, a), (_, b) in zip(levels, levels[1:]) if a != b)
    for k in (moved - 1, moved):
        path = tmp_path / f"cut{k}.jsonl"
        code, _ = run(path, "--max-steps", str(k))
        assert code == 3
        code, resumed = run(path)
        assert code == 0 and resumed["stopped"] == "hopf" and resumed["resumed"] >= k
        assert len(resumed["points"]) == len(whole["points"])
        for a, b in zip(resumed["points"], whole["points"]):
            assert a["value"] == pytest.approx(b["value"], rel=1e-9, abs=1e-9)
            assert a["f0_hz"] == pytest.approx(b["f0_hz"], rel=1e-9)
