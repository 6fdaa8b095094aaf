"""The numerical libraries' thread pools: one thread where their matrices are small or
where processes already share the cores.

casvoice's dense linear algebra is on small matrices: the coupled branch's 210 × 210 ones
(the monodromy's T^K, the augmented Newton systems, the multipliers' eigenvalues), a tube's
100 × 100 FEM eigenproblem. A threaded BLAS does not pay there: on a 2-core machine that
other processes share, OpenBLAS' second thread waits for a core and the first for it.
Measured on this project's 2-core VM under a load of ~9 (docs/continuation.md): eigvals of
a 210 × 210 matrix 0.23 s with two threads, 0.033 s with one; a 12-step branch of set 2
82 s against 6.6 s. A sweep's own process computing points beside one worker
(:mod:`casvoice.sweeps`): 52 tubes in 4.2-5.5 s with its two default threads, 2.5-2.8 s
with one.

Two ways, for two kinds of process:

* :func:`single_threaded_children`: the environment for processes spawned inside, which
  read it when their libraries load (a sweep's spawned workers; forked ones inherit this
  process's count instead);
* :func:`single_threaded`: this process, where NumPy is already loaded: the BLAS' own
  thread count set for the block and restored after, by threadpoolctl (OpenBLAS, MKL or
  BLIS, on any platform).

Neither changes anything where the user chose a count (``OPENBLAS_NUM_THREADS``,
``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``).
"""

from __future__ import annotations

import contextlib
import os

#: The environment variables by which a user sets the libraries' threads: any set wins.
USER_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded():
    """Run the block with one BLAS thread in this process, then restore the count."""
    if any(os.environ.get(k) for k in USER_THREAD_VARIABLES):
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


@contextlib.contextmanager
def single_threaded_children():
    """Run the block with one thread per library in the environment of the processes it
    spawns (each variable the user did not set), then restore the environment."""
    saved = {k: os.environ.get(k) for k in USER_THREAD_VARIABLES}
    for k in USER_THREAD_VARIABLES:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
