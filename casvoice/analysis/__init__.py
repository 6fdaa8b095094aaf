"""Analysis of model results: in-vacuo fold modes, pulse metrics, spectra, inverse filtering.

Each concept lives in its own module (``casvoice.analysis.modes``, …); import from there.
"""
