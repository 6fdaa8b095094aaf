"""One BLAS thread while a coupled branch is continued.

The coupled map's linear algebra is on 210 × 210 matrices (the monodromy's T^K, the
augmented Newton systems, the multipliers' eigenvalues), too small for a threaded BLAS to
pay: on a 2-core machine that other processes share, OpenBLAS' second thread waits for a
core and the first for it. Measured on this project's 2-core VM under a load of ~9 (docs/
continuation.md): eigvals of a 210 × 210 matrix 0.23 s with two threads, 0.033 s with one;
a 12-step branch of set 2 82 s against 6.6 s. Sweeps' workers are set to one thread by
their environment (:mod:`casvoice.sweeps`); a continuation runs in the caller's process,
where numpy is already loaded, so the BLAS' own thread count is set for the time of the
continuation and restored after, by threadpoolctl (OpenBLAS, MKL or BLIS, on any platform).
Nothing is changed where the user chose a count (``OPENBLAS_NUM_THREADS``,
``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``).
"""

from __future__ import annotations

import contextlib
import os

#: The environment variables by which a user sets the BLAS' threads: any of them set wins.
USER_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded():
    """Run the block with one BLAS thread (module text), then restore the count."""
    if any(os.environ.get(k) for k in USER_THREAD_VARIABLES):
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
