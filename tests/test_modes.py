"""In-vacuo fold modes (Fig. 2.3) against independent truths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from casvoice.analysis.mode_plots import plot_fold_modes
from casvoice.analysis.modes import all_fold_modes, fold_modes
from casvoice.inverse import invert_stiffness, natural_frequencies
from casvoice.parameters import GlottisParameters
from casvoice.presets import get_preset

P0 = GlottisParameters()


@settings(max_examples=30, deadline=None)
@given(m=st.floats(1e-5, 1e-3), m3=st.floats(0.0, 1e-3), k=st.floats(10.0, 2000.0),
       q=st.floats(0.05, 0.45))
def test_symmetric_rod_analytic(m, m3, k, q):
    """m1 = m2 = m, k1 = k2 = k: translation ω² = 2k/(2m + m3), rotation ω² = 4q² k/m."""
    p = P0.with_(m11=m, m12=m, m13=m3, k11=k, k12=k, l=q * P0.L)
    fm = fold_modes(p, 1)
    w_tr = math.sqrt(2 * k / (2 * m + m3))
    w_rot = math.sqrt(4 * q * q * k / m)
    want = sorted([w_tr, w_rot])
    np.testing.assert_allclose(fm.omegas, want, rtol=1e-9)
    if abs(w_tr - w_rot) > 1e-3 * w_tr:  # distinct: shapes are (1, 1) and (1, −1)
        shapes = {("tr" if abs(s[0] - s[1]) < 1e-6 else "rot"): s for s in fm.shapes.T}
        np.testing.assert_allclose(shapes["tr"], [1, 1], atol=1e-6)
        assert abs(shapes["rot"][0] + shapes["rot"][1]) < 1e-6
        assert fm.node(int(np.argmin(np.abs(fm.omegas - w_rot)))) == pytest.approx(P0.L / 2)
        # the translation has no node (not one 1e13 m away from the eigensolver's rounding)
        assert fm.node(int(np.argmin(np.abs(fm.omegas - w_tr)))) == math.inf


@pytest.mark.parametrize("preset", ["glottis", "glottis-asym", "glottis-stiff"])
def test_mass_orthogonality_and_normalisation(preset):
    params = get_preset(preset).parameters
    for fm in all_fold_modes(params).values():
        phi = fm.mass_normalised
        np.testing.assert_allclose(phi.T @ fm.M @ phi, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(phi.T @ fm.K @ phi, np.diag(fm.omegas**2), rtol=1e-10,
                                   atol=1e-8 * fm.omegas[-1] ** 2)
        # generalised eigen-equation K φ = ω² M φ, column by column
        for n in range(2):
            np.testing.assert_allclose(fm.K @ phi[:, n], fm.omegas[n] ** 2 * fm.M @ phi[:, n],
                                       rtol=1e-10, atol=1e-10 * np.abs(fm.K @ phi[:, n]).max())
            s = fm.shapes[:, n]
            assert np.abs(s).max() == pytest.approx(1.0)
            assert s[np.argmax(np.abs(s))] > 0
            np.testing.assert_allclose(s / np.linalg.norm(s),
                                       phi[:, n] / np.linalg.norm(phi[:, n]), atol=1e-12)
            x0 = fm.node(n)
            assert fm.displacement(x0, n) == pytest.approx(0.0, abs=1e-12)
        assert tuple(fm.frequencies_hz) == pytest.approx(natural_frequencies(params, fm.fold),
                                                         rel=1e-12)


def test_default_frequencies_and_asymmetry():
    fm = all_fold_modes(P0)
    np.testing.assert_allclose(fm["fold1"].frequencies_hz, [99.77392560, 105.09606125], rtol=1e-9)
    np.testing.assert_allclose(fm["fold2"].frequencies_hz, fm["fold1"].frequencies_hz)
    asym = all_fold_modes(get_preset("glottis-asym").parameters)
    np.testing.assert_allclose(asym["fold1"].frequencies_hz, fm["fold1"].frequencies_hz)
    assert asym["fold2"].frequencies_hz[0] < fm["fold2"].frequencies_hz[0]  # heavier → lower


@pytest.mark.parametrize("targets, q", [((100.0, 105.0), 0.35), ((150.0, 240.0), 0.25)])
def test_inversion_targets_are_mode_frequencies(targets, q):
    for branch in ("thesis", "other"):
        res = invert_stiffness(*targets, q, branch=branch)
        p = res.apply_to(P0)
        for fm in all_fold_modes(p).values():
            np.testing.assert_allclose(fm.frequencies_hz, targets, rtol=1e-9)


def test_plot_fold_modes(tmp_path):
    fig = plot_fold_modes(P0)
    axes = fig.get_axes()
    assert len(axes) == 4
    titles = [ax.get_title() for ax in axes]
    assert any("99.77 Hz" in t for t in titles) and any("105.10 Hz" in t for t in titles)
    out = tmp_path / "modes.png"
    fig.savefig(out, dpi=50)
    assert out.stat().st_size > 1000
