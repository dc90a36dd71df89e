"""BLAS threads for many small dense problems.

Eigenvalues and products of matrices of a few hundred rows gain nothing from BLAS threads, and on a busy
machine OpenBLAS's threads spin against each other: an eigenvalue problem of order 126 took 0.92 s with
the default threads beside another busy process and 0.017 s with one. Code that does many such small
operations runs under :func:`one_blas_thread`; the large products (the solver, the simulator) keep the
default.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread():
    """A context in which BLAS uses one thread (``threadpoolctl``)."""
    return threadpool_limits(limits=1, user_api="blas")
