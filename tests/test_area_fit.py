"""The inverse of the Webster eigenproblem: an area function fitted to formants."""

import numpy as np
import pytest

from casvoice.errors import ParameterError
from casvoice.inverse.area_fit import fit_area_function, reshaped
from casvoice.tract.geometry import oe
from casvoice.tract.resonances import formants


def test_round_trip_recovers_a_known_reshaping():
    """oe reshaped by known coefficients gives four formants; fitting oe to them with two
    coefficients (overdetermined, the truth near the start) recovers the coefficients.
    (With as many coefficients as formants the answer is not unique: other area functions
    share the same first formants, and the fit finds one of them.)"""
    truth = np.array([0.1, -0.05])
    made = reshaped(oe(), truth)
    targets = formants(made, 100, 4, curved=False)
    fit = fit_area_function(oe(), targets, n_basis=2, smoothing=0.0)
    np.testing.assert_allclose(fit.coefficients, truth, atol=1e-6)
    np.testing.assert_allclose(fit.formants_hz, targets, rtol=1e-9)
    assert fit.a0 == oe().area[0]  # every basis function vanishes at the glottis


def test_the_inertance_is_held():
    fit = fit_area_function(oe(), [500, 1500, 2500], n_basis=6, inertance=3.0e3,
                            smoothing=1e-7)
    assert fit.inertance == pytest.approx(3.0e3, rel=1e-6)
    assert np.max(np.abs(fit.relative_errors)) < 1e-3
    assert np.all(fit.geometry.area > 0)


@pytest.mark.parametrize("targets,kw,msg", [
    ([660, 600], {}, "increase"),
    ([-5, 600], {}, "positive"),
    ([660, 1350], {"n_basis": 0}, "n_basis"),
    ([660, 1350], {"inertance": -1.0}, "inertance"),
])
def test_bad_targets_are_refused(targets, kw, msg):
    with pytest.raises(ParameterError, match=msg):
        fit_area_function(oe(), targets, **kw)
