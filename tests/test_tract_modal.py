"""The tract's TR-BDF2 step in its eigenbasis (:mod:`casvoice.tract.modal`,
:mod:`casvoice.engines.modal_step`) against independent truths: the system matrix it
diagonalises, a uniform tube's quarter-wave resonances and its mouth's reflection loss, the
nodal TR-BDF2 step (two LDLᵀ solves: another algorithm for the same discrete map), and the
coupled engine's runs in both forms."""

from __future__ import annotations

import numpy as np
import pytest

import casvoice
from casvoice.engines.coupled import MODAL_MIN_STEPS, use_modal
from casvoice.engines.modal_step import basis
from casvoice.engines.scheme import get_scheme
from casvoice.errors import ParameterError
from casvoice.presets import get_preset
from casvoice.tract import geometry
from casvoice.tract.fem import mouth_velocity, tract_system
from casvoice.tract.modal import modal_basis, system_matrices
from casvoice.tract.steps import get_tract_method

DT = 2e-5


@pytest.fixture(scope="module")
def oe():
    return tract_system(geometry.oe(), 100)


def _blockdiag(mb):
    out = np.zeros((2 * mb.n, 2 * mb.n))
    for b in range(mb.n):
        out[2 * b: 2 * b + 2, 2 * b: 2 * b + 2] = [[mb.A[0][b], mb.A[1][b]],
                                                   [mb.A[2][b], mb.A[3][b]]]
    return out


@pytest.mark.parametrize("normalised", [False, True])
def test_the_basis_diagonalises_the_tract(oe, normalised):
    """Q blockdiag(A_b) Q⁻¹ = A and β = Q⁻¹B, for the raw basis and the one normalised on
    μ_1 and the mouth velocity (the coupled step's)."""
    mb = basis(oe) if normalised else modal_basis(oe.arrays)
    A, B = system_matrices(oe.arrays)
    n = mb.n
    # compared in the energy-scaled coordinates D y (ξ in m²/s and μ in Pa differ by ~1e8):
    # there an error is relative to the state's energy, not to the units
    a = oe.arrays
    d = np.concatenate([np.sqrt(a.rho * a.k_diag), np.sqrt(a.m_diag)])
    Q, Q_inv = d[:, None] * mb.Q, mb.Q_inv / d[None, :]
    assert np.linalg.norm(Q @ Q_inv - np.eye(2 * n)) < 1e-10
    As = d[:, None] * A / d[None, :]
    assert np.linalg.norm(Q @ _blockdiag(mb) @ Q_inv - As) < 1e-10 * np.linalg.norm(As)
    beta = np.empty(2 * n)
    beta[0::2], beta[1::2] = mb.beta
    np.testing.assert_allclose(Q @ beta, d * B, atol=1e-10 * np.abs(d * B).max())


def test_the_normalised_basis_reads_mu1_and_the_mouth_velocity_as_plain_sums(oe):
    mb = basis(oe)
    n = mb.n
    mu1 = mb.Q[n]
    vm = mouth_velocity(mb.Q[n - 2], mb.Q[n - 1], float(oe.arrays.ds_last))
    np.testing.assert_allclose(mu1[0: 2 * n - 2: 2], 1, atol=1e-9)
    np.testing.assert_allclose(mu1[1: 2 * n - 2: 2], 0, atol=1e-9)
    np.testing.assert_allclose(vm[0: 2 * n - 2: 2], 0, atol=1e-9 * np.abs(vm).max())
    np.testing.assert_allclose(vm[1: 2 * n - 2: 2], 1, atol=1e-9)


def test_a_uniform_tubes_modes_are_quarter_wave_with_the_mouths_reflection_loss():
    """Closed at the glottis, a resistance θρc at the mouth: f_k = (2k − 1) c / 4L, and every
    mode decays at the round trip's reflection loss, α = (c / 2L) ln((1 − θ)/(1 + θ)) (1/s);
    the FEM's frequency error falls as h² (N = 100 → 200: 4×)."""
    L, theta = 0.17, 0.06
    k = np.arange(1, 6)
    errors = []
    for n_elements in (100, 200):
        s = tract_system(geometry.uniform(L, 3e-4), n_elements, theta=theta)
        mb = modal_basis(s.arrays)
        f_exact = (2 * k - 1) * s.c / (4 * L)
        alpha_exact = s.c / (2 * L) * np.log((1 - theta) / (1 + theta))
        errors.append(np.abs(mb.A[1][:5] / (2 * np.pi) / f_exact - 1))
        np.testing.assert_allclose(mb.A[0][:5], alpha_exact, rtol=3e-3)
        assert np.all(mb.A[0][:5] == mb.A[3][:5])  # a complex pair's block (α, ω; −ω, α)
    assert errors[0].max() < 1e-3
    order = np.log2(errors[0][1:] / errors[1][1:])  # mode 1's error is near rounding
    np.testing.assert_allclose(order, 2, atol=0.1)


@pytest.mark.parametrize("h", [DT, 0.37 * DT])
def test_the_modal_step_is_the_nodal_trbdf2_step(oe, h):
    """A full and a shortened (switching) step from a random state and inputs."""
    rng = np.random.default_rng(7)
    n = oe.n_elements + 1
    xi, mu = rng.normal(size=n) * 1e-6, rng.normal(size=n) * 100
    v0, v1 = 3.0, -2.0
    xi_ref, mu_ref = get_tract_method("trbdf2").step(xi, mu, v0, v1, h, oe.arrays)
    for mb in (modal_basis(oe.arrays), basis(oe)):
        xi_m, mu_m = mb.to_nodal(mb.step(mb.to_modal(xi, mu), v0, v1, h))
        assert np.abs(xi_m - xi_ref).max() < 1e-11 * np.abs(xi_ref).max()
        assert np.abs(mu_m - mu_ref).max() < 1e-11 * np.abs(mu_ref).max()
    # the full step's precomputed coefficients are the step itself (it is linear)
    mb = basis(oe)
    z = mb.to_modal(xi, mu)
    f = mb.full(DT)
    z1, z2 = z[0::2], z[1::2]
    out = mb.step(z, v0, v1, DT)
    np.testing.assert_allclose(f.T[0] * z1 + f.T[1] * z2 + f.P0[0] * v0 + f.P1[0] * v1,
                               out[0::2], atol=1e-12 * np.abs(out).max())
    np.testing.assert_allclose(f.T[2] * z1 + f.T[3] * z2 + f.P0[1] * v0 + f.P1[1] * v1,
                               out[1::2], atol=1e-12 * np.abs(out).max())


def test_a_defective_tract_has_no_basis_and_the_choice_is_checked(oe):
    """θ → ∞ (R → 0) makes the system defective: the basis is refused by name, ``auto``
    falls back to the nodal step and ``modal`` says why it cannot."""
    stiff = tract_system(geometry.oe(), 100, theta=1e6)
    with pytest.raises(ParameterError, match="ill-conditioned"):
        modal_basis(stiff.arrays)
    acc, thesis = get_scheme("accurate"), get_scheme("thesis")
    assert not use_modal(acc, stiff, 10 * MODAL_MIN_STEPS, "auto")
    with pytest.raises(ParameterError, match="ill-conditioned"):
        use_modal(acc, stiff, 10, "modal")
    assert use_modal(acc, oe, MODAL_MIN_STEPS, "auto")
    assert not use_modal(acc, oe, MODAL_MIN_STEPS - 1, "auto")
    assert not use_modal(acc, oe, 10 * MODAL_MIN_STEPS, "nodal")
    assert not use_modal(thesis, oe, 10 * MODAL_MIN_STEPS, "auto")
    with pytest.raises(ParameterError, match="TR-BDF2"):
        use_modal(thesis, oe, 10, "modal")
    with pytest.raises(ParameterError, match="tract_basis must be one of"):
        use_modal(acc, oe, 10, "eigen")
    with pytest.raises(ParameterError, match="no tract"):
        casvoice.simulate("glottis", 0.01, tract_basis="modal")


@pytest.fixture(scope="module")
def runs():
    """The feedback preset's first 0.08 s (onset and closures) in both forms of its tract."""
    model = get_preset("feedback")
    return {b: casvoice.simulate(model, 0.08, DT, "accurate", tract_basis=b)
            for b in ("nodal", "modal")}


def test_the_coupled_runs_agree_in_both_forms(runs):
    """To rounding over the first 2000 steps (measured 2e-11 of the signals' range), and
    over 4000 steps with 19 switches (shortened steps: the modal step's other branch) in
    between (measured 1.4e-10; an oscillator's phase carries the rounding forward)."""
    a, b = runs["nodal"], runs["modal"]
    assert (a.tract_basis, b.tract_basis) == ("nodal", "modal")
    assert len(a.switch_times) >= 4 and np.array_equal(a.steps, b.steps)
    first = slice(0, 2000)
    for name in ("p_c", "p_mouth", "v_mouth"):
        x, y = getattr(a, name), getattr(b, name)
        scale = np.abs(x).max()
        assert np.abs(x[first] - y[first]).max() < 1e-9 * scale, name
        assert np.abs(x - y).max() < 1e-8 * scale, name
    np.testing.assert_allclose(b.switch_times, a.switch_times, rtol=0, atol=1e-9)
    za, zb = a.final_state.z, b.final_state.z
    assert np.abs(za - zb).max() < 1e-8 * np.abs(za).max()
    mu = a.snapshots["mu"]
    assert np.abs(mu - b.snapshots["mu"]).max() < 1e-8 * np.abs(mu).max()


def test_a_modal_run_continues_as_a_nodal_one(runs):
    """The modal run's final state is nodal (the RunState every engine reads): continued by
    the nodal step it gives what the nodal run's own continuation gives."""
    model = get_preset("feedback")
    c = {b: casvoice.simulate(model, 0.01, DT, "accurate", tract_basis="nodal",
                              state=runs[b].final_state) for b in ("nodal", "modal")}
    scale = np.abs(c["nodal"].p_c).max()
    assert np.abs(c["nodal"].p_c - c["modal"].p_c).max() < 1e-8 * scale
