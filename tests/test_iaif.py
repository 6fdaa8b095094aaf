"""IAIF (spec §7) on a synthetic vowel with a known tract and a known source, then on the
coupled model against its Webster resonances (thesis Table 4.1, Fig. 4.2)."""

import numpy as np
import pytest
from scipy import signal

from casvoice.analysis.iaif import flow_agreement, iaif, lpc, lpc_formants, simulation_iaif
from casvoice.analysis.pulses import LFPulse
from casvoice.engines import simulate
from casvoice.errors import ParameterError
from casvoice.presets import get_preset
from casvoice.tract.resonances import resistive

FS = 10000.0
FORMANTS = [(500.0, 60.0), (1500.0, 90.0), (2500.0, 120.0), (3500.0, 160.0)]


def all_pole(formants, fs):
    a = np.array([1.0])
    for f, b in formants:
        r, th = np.exp(-np.pi * b / fs), 2 * np.pi * f / fs
        a = np.convolve(a, [1, -2 * r * np.cos(th), r * r])
    return a


def test_lpc_recovers_an_all_pole_filter():
    """White noise through a known 8th-order all-pole filter: LPC gives back its poles."""
    a = all_pole(FORMANTS, FS)
    x = signal.lfilter([1.0], a, np.random.default_rng(0).normal(size=200_000))
    f, b = lpc_formants(lpc(x, 8, window="boxcar"), FS)
    np.testing.assert_allclose(f, [p[0] for p in FORMANTS], rtol=5e-3)
    np.testing.assert_allclose(b, [p[1] for p in FORMANTS], rtol=0.15)


def test_iaif_on_a_synthetic_vowel():
    """An LF pulse train at 100 Hz through four known resonances and a lip radiation
    (1 − 0.99 z⁻¹): IAIF finds the resonances within 1 % and the flow with correlation
    above 0.99 (measured 0.996)."""
    T0 = 0.01
    lf = LFPulse(0.45 * T0, 0.6 * T0, 0.02 * T0, T0)
    t = np.arange(int(0.4 * FS)) / FS
    U = lf.flow(t)
    p = signal.lfilter([1, -0.99], [1.0], signal.lfilter([1.0], all_pole(FORMANTS, FS), U))
    seg = slice(int(0.1 * FS), None)
    res = iaif(p[seg], FS, lip=0.99)
    np.testing.assert_allclose(res.formants_hz[:4], [f for f, _ in FORMANTS], rtol=0.01)
    agree = flow_agreement(res.flow, U[seg], FS)
    assert agree["correlation"] > 0.99 and agree["lag_s"] < 5e-4


@pytest.fixture(scope="module")
def feedforward():
    return simulate(get_preset("feedforward"), duration=0.6)


def test_iaif_of_the_coupled_model(feedforward):
    """Formants from the mouth pressure against the tract's resistive resonances, and the
    recovered flow against the model's, delayed by the sound's travel through the tract."""
    res, t, ug = simulation_iaif(feedforward)
    ref = resistive(feedforward.system, count=4).frequencies_hz
    np.testing.assert_allclose(res.formants_hz[:4], ref, rtol=0.03)
    agree = flow_agreement(res.flow, ug, res.fs)
    assert agree["correlation"] > 0.93
    travel = feedforward.system.s[-1] / feedforward.system.c  # ≈ 0.5 ms through oe
    assert abs(agree["lag_s"] - travel) <= 2e-4
    assert agree["correlation"] > agree["correlation_at_zero_lag"] + 0.05


def test_iaif_input_checks(feedforward):
    with pytest.raises(ParameterError, match="divide"):
        simulation_iaif(feedforward, fs=7000.0)
    with pytest.raises(ParameterError, match="source"):
        simulation_iaif(feedforward, source="lips")
    with pytest.raises(ParameterError, match="longer"):
        iaif(np.ones(10), FS)


def test_iaif_command(capsys, tmp_path):
    import json

    from casvoice.cli import main

    png = tmp_path / "iaif.png"
    assert main(["iaif", "--duration", "0.4", "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(out["formants_hz"][:4], out["webster_hz"], rtol=0.03)
    assert out["flow_correlation"] > 0.9 and 2e-4 <= out["flow_delay_s"] <= 7e-4
    assert png.stat().st_size > 10_000
    assert main(["iaif", "--duration", "0.05"]) == 2
    assert "duration" in capsys.readouterr().err
