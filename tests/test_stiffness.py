"""Inverse stiffness problem (2.23): round trips, both branches, the existence condition."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from casvoice._generated import stiffness as gen
from casvoice.errors import NoRealSolutionError, ParameterError
from casvoice.inverse import admissible_ranges, invert_stiffness, natural_frequencies
from casvoice.inverse.stiffness import stiffness_rootfinder
from casvoice.parameters import GlottisParameters
from casvoice.presets import get_preset

P0 = GlottisParameters()
MASSES = (P0.m11, P0.m12, P0.m13)


def _roundtrip(res, params=P0):
    """Eigenfrequencies (Hz) of the inverted fold, by scipy.linalg.eigh (independent)."""
    p = params.with_(**{f"k{res.fold}1": res.k1, f"k{res.fold}2": res.k2,
                        "l": res.l_ratio * params.L})
    return natural_frequencies(p, res.fold)


def test_spec_example_thesis_branch():
    res = invert_stiffness(100.0, 105.0, 0.35)
    assert res.branch == "thesis"
    assert res.k1 == pytest.approx(124.0, rel=0.01)
    assert res.k2 == pytest.approx(69.0, rel=0.01)
    # measured closed-form values (derivations/stiffness.py report())
    assert res.k1 == pytest.approx(124.589048, rel=1e-8)
    assert res.k2 == pytest.approx(68.859284, rel=1e-8)
    f = _roundtrip(res)
    assert f == pytest.approx((100.0, 105.0), rel=1e-9)
    assert (res.f1_hz, res.f2_hz) == pytest.approx((100.0, 105.0), rel=1e-9)
    assert res.residual < 1e-12
    assert res.closed_form_deviation < 1e-9


def test_spec_example_other_branch():
    res = invert_stiffness(100.0, 105.0, 0.35, branch="other")
    assert res.k1 == pytest.approx(136.464200, rel=1e-8)
    assert res.k2 == pytest.approx(62.867131, rel=1e-8)
    assert _roundtrip(res) == pytest.approx((100.0, 105.0), rel=1e-9)
    assert set(res.branches) == {"thesis", "other"}
    thesis = invert_stiffness(100.0, 105.0).branches["thesis"]
    assert res.branches["thesis"] == pytest.approx(thesis)


def test_published_stiffness_is_close_to_targets():
    # The published rounded k = (124, 69) N/m give 99.77 / 105.10 Hz.
    f = natural_frequencies(P0, 1)
    assert f == pytest.approx((100.0, 105.0), rel=3e-3)


def test_closed_form_is_a_root_of_r():
    branches = gen.stiffness_branches(100.0, 105.0, *MASSES, P0.L, 0.35 * P0.L)
    for name, (k1, k2) in zip(("thesis", "other"), branches, strict=True):
        for f in (100.0, 105.0):
            r = gen.r_at_frequency(f, k1, k2, *MASSES, P0.L, 0.35 * P0.L)
            scale = (2 * math.pi * f) ** 4 * (MASSES[0] * MASSES[1]
                                               + (MASSES[0] + MASSES[1]) * MASSES[2] / 4)
            assert abs(r) / scale < 1e-12, name


def test_newton_from_a_poor_guess_converges_to_a_branch():
    import casadi as ca

    solver = stiffness_rootfinder()
    p = ca.DM([100.0, 105.0, *MASSES, P0.L, 0.35 * P0.L])
    k = np.array(solver(ca.DM([110.0, 80.0]), p)).ravel()
    res = invert_stiffness(100.0, 105.0)
    assert any(np.allclose(k, b, rtol=1e-9) for b in res.branches.values())


def test_existence_range_at_spec_example():
    r = admissible_ranges(100.0, 105.0, 0.35)
    assert r.exists
    lo, hi = r.l_ratio_range
    assert lo == pytest.approx(0.328747, abs=1e-6)
    assert hi == pytest.approx(0.360477, abs=1e-6)
    assert r.min_ratio == pytest.approx(1.017708, abs=1e-6)
    assert lo < r.optimal_l_ratio < hi


@pytest.mark.parametrize("end", [0, 1])
def test_l_ratio_bounds_are_sharp(end):
    lo_hi = admissible_ranges(100.0, 105.0, 0.35).l_ratio_range
    q = lo_hi[end]
    inward = 1 + 1e-6 if end == 0 else 1 - 1e-6
    outward = 1 - 1e-6 if end == 0 else 1 + 1e-6
    res = invert_stiffness(100.0, 105.0, q * inward)
    assert _roundtrip(res) == pytest.approx((100.0, 105.0), rel=1e-9)
    with pytest.raises(NoRealSolutionError) as exc:
        invert_stiffness(100.0, 105.0, q * outward)
    msg = str(exc.value)
    assert f"{lo_hi[0]:.6g}" in msg and f"{lo_hi[1]:.6g}" in msg and "l/L" in msg


def test_ratio_bound_is_sharp():
    q = 0.3
    rho = admissible_ranges(100.0, 200.0, q).min_ratio
    res = invert_stiffness(100.0, 100.0 * rho * (1 + 1e-6), q)
    assert _roundtrip(res) == pytest.approx((100.0, 100.0 * rho * (1 + 1e-6)), rel=1e-9)
    with pytest.raises(NoRealSolutionError) as exc:
        invert_stiffness(100.0, 100.0 * rho * (1 - 1e-6), q)
    assert f"f2/f1 >= {rho:.6g}" in str(exc.value)


def test_spec_says_l_must_be_adjusted_when_close():
    with pytest.raises(NoRealSolutionError, match="l/L"):
        invert_stiffness(100.0, 105.0, 0.30)
    with pytest.raises(NoRealSolutionError):
        invert_stiffness(100.0, 101.0, 0.35)
    q_star = admissible_ranges(100.0, 101.0).optimal_l_ratio
    res = invert_stiffness(100.0, 101.0, q_star)
    assert _roundtrip(res) == pytest.approx((100.0, 101.0), rel=1e-9)


def test_asymmetric_fold_two():
    params = get_preset("glottis-asym").parameters
    res = invert_stiffness(100.0, 105.0, 0.35, params, fold=2)
    assert _roundtrip(res, params) == pytest.approx((100.0, 105.0), rel=1e-9)
    sym = invert_stiffness(100.0, 105.0, 0.35, params, fold=1)
    assert abs(res.k1 - sym.k1) > 1.0  # heavier narrow-end mass → different springs
    with pytest.raises(ParameterError, match="asymmetric"):
        res.apply_to(params)
    both = res.apply_to(params, folds=(2,))
    assert natural_frequencies(both, 2) == pytest.approx((100.0, 105.0), rel=1e-9)


def test_symmetric_apply_to_sets_both_folds():
    res = invert_stiffness(120.0, 130.0, 0.34)
    p = res.apply_to(P0)
    for j in (1, 2):
        assert natural_frequencies(p, j) == pytest.approx((120.0, 130.0), rel=1e-9)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"f1": 105.0, "f2": 100.0}, "f1 < f2"),
        ({"f1": 100.0, "f2": 100.0}, "f1 < f2"),
        ({"f1": -1.0, "f2": 100.0}, "f1"),
        ({"f1": 100.0, "f2": 105.0, "l_ratio": 0.5}, "l/L"),
        ({"f1": 100.0, "f2": 105.0, "l_ratio": 0.0}, "l/L"),
        ({"f1": 100.0, "f2": 105.0, "fold": 3}, "fold"),
        ({"f1": 100.0, "f2": 105.0, "branch": "minus"}, "branch"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        invert_stiffness(**kwargs)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    f1=st.floats(30.0, 600.0),
    ratio=st.floats(1.005, 4.0),
    u=st.floats(0.01, 0.99),
    branch=st.sampled_from(["thesis", "other"]),
    mass_scale=st.tuples(st.floats(0.5, 2.0), st.floats(0.5, 2.0), st.floats(0.0, 2.0)),
)
def test_roundtrip_property(f1, ratio, u, branch, mass_scale):
    params = P0.with_(m11=P0.m11 * mass_scale[0], m12=P0.m12 * mass_scale[1],
                      m13=P0.m13 * mass_scale[2])
    lo, hi = admissible_ranges(f1, f1 * ratio, 0.35, params).l_ratio_range
    q = lo + u * (hi - lo)
    res = invert_stiffness(f1, f1 * ratio, q, params, branch=branch)
    assert res.k1 > 0 and res.k2 > 0
    assert _roundtrip(res, params) == pytest.approx((f1, f1 * ratio), rel=1e-9)
    # outside the stated interval there is no solution
    for q_out in (lo * (1 - 1e-3), hi * (1 + 1e-3)):
        if 0 < q_out < 0.5:
            with pytest.raises(NoRealSolutionError):
                invert_stiffness(f1, f1 * ratio, q_out, params)
