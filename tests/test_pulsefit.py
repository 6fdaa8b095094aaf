"""Optimal pulse fitting (spec §7, Fig. 5.1): the integrator, a round trip, and the
non-uniqueness the thesis found."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from casvoice.analysis.pulses import LFPulse
from casvoice.errors import ParameterError
from casvoice.inverse.pulsefit import fit_pulse, pulse_flow
from casvoice.parameters import GlottisParameters

A, T = 5.8e-4, 5.2e-3  # peak opening (m) and open time (s) of the reference glottis


def exact_flow(p: GlottisParameters, t):
    """(2.12) with ΔW1 = A sin(πt/T), by SciPy's Radau at tight tolerances."""
    Cg = 12 * p.mu * p.A_o * p.L2 / p.h

    def f(tt, v):
        d = A * np.sin(np.pi * tt / T)
        return [(p.p_sub - 0.5 * p.rho * (p.A_o / p.A_m) ** 2 * v[0] ** 2
                 - (Cg / d**3 + p.C_VT) * v[0]) / (p.C_iner * p.A_o)]

    sol = solve_ivp(f, (t[0], t[-1]), [0.0], method="Radau", t_eval=t, rtol=1e-12, atol=1e-14)
    return p.A_o * sol.y[0]


def test_bdf2_pulse_converges_at_second_order():
    p = GlottisParameters(C_VT=0.3)
    errs = []
    for n in (500, 1000, 2000, 4000):
        t, flow = pulse_flow(p, A, T, n)
        errs.append(np.max(np.abs(flow - exact_flow(p, t))) / np.max(flow))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))  # measured 1.87, 1.95, 1.89
    assert np.all((orders[1:] > 1.85) & (orders[1:] < 2.2)), (errs, orders)
    assert errs[2] < 2e-4  # the default n = 2000


def test_fit_recovers_the_parameters_that_made_the_target():
    base = GlottisParameters()
    true = base.with_(C_iner=2000.0, L2=1.5 * base.L2, C_VT=0.5)
    _, target = pulse_flow(true, A, T)
    fit = fit_pulse(target, A, T, params=base, regularization=0.0)
    assert fit.success and fit.rms_rel < 1e-9 and fit.rms_rel_start > 0.05
    # an exact target: the parameters are recovered to the misfit over the smallest singular
    # value (measured errors 8e-11, 2e-9 and 2e-9 relative at rms 1e-11 and σ_min 0.03): the
    # tolerances leave three decades for other machines' optimiser paths
    assert fit.parameters["C_iner"] == pytest.approx(2000.0, rel=1e-6)
    assert fit.parameters["C_g"] == pytest.approx(true.C_g, rel=1e-6)
    assert fit.parameters["C_VT"] == pytest.approx(0.5, rel=1e-6)
    assert fit.unique


def test_with_p_sub_free_the_optimum_is_not_unique():
    """Scaling C_iner, C_g and p_sub together leaves (2.12) unchanged but for the small
    mouth term: a singular value near zero along (1, 1, ·, 1)/√3 in log-parameters."""
    lf = LFPulse(0.7 * T, 0.9 * T, 0.02 * T, T)
    peak = np.max(lf.flow(np.linspace(0, T, 2001)))

    def target(t):
        return lf.flow(t) * 0.99e-3 / peak

    three = fit_pulse(target, A, T)
    assert three.success and three.rms_rel < 0.5 * three.rms_rel_start and three.unique
    four = fit_pulse(target, A, T, free=("C_iner", "C_g", "C_VT", "p_sub"))
    assert not four.unique and four.singular_values[-1] < 1e-4
    d = four.null_direction
    direction = np.sign(d["C_iner"]) * np.array([d["C_iner"], d["C_g"], d["p_sub"]])
    np.testing.assert_allclose(direction, np.ones(3) / np.sqrt(3), atol=0.02)
    assert four.rms_rel <= three.rms_rel + 1e-6  # a free p_sub cannot fit worse


def test_pulse_fit_input_checks():
    with pytest.raises(ParameterError, match="exceed"):
        pulse_flow(GlottisParameters(), 1e-6, T)
    with pytest.raises(ParameterError, match="free"):
        fit_pulse(np.zeros(2001), A, T, free=("k11",))
    with pytest.raises(ParameterError, match="samples"):
        fit_pulse(np.ones(10), A, T)


def test_pulsefit_command(capsys, tmp_path):
    import json

    from casvoice.cli import main

    png = tmp_path / "fit.png"
    assert main(["pulsefit", "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] and out["unique"] and out["rms_rel"] < 0.5 * out["rms_rel_start"]
    assert set(out["parameters"]) == {"C_iner", "C_g", "C_VT"} and png.stat().st_size > 10_000
    assert main(["pulsefit", "--free", "k11"]) == 2
    assert main(["pulsefit", "--lf", "0.7,0.9"]) == 2
    assert "TP,TE,TA" in capsys.readouterr().err
