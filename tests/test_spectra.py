"""Spectra of simulated signals (casvoice.analysis.spectra) against SciPy's."""

import numpy as np
import pytest


@pytest.mark.parametrize("n", [1000, 1001])
@pytest.mark.parametrize("window", ["hann", "boxcar", "hamming"])
def test_the_periodogram_is_scipys(n, window):
    """casvoice's periodogram on NumPy's FFT against scipy.signal.periodogram (the truth):
    the same bins and powers to rounding, for even and odd lengths (the Nyquist bin)."""
    from scipy import signal

    from casvoice.analysis.spectra import periodogram

    rng = np.random.default_rng(n)
    x = rng.standard_normal(n) + 0.3 * np.sin(2 * np.pi * 0.07 * np.arange(n)) + 2.0
    f, P = periodogram(x, 8000.0, window)
    f_ref, P_ref = signal.periodogram(x - x.mean(), fs=8000.0, window=window,
                                      scaling="spectrum")
    np.testing.assert_allclose(f, f_ref, rtol=1e-14, atol=0)
    np.testing.assert_allclose(P, P_ref, rtol=1e-10, atol=1e-14 * P_ref.max())
