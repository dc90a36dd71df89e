"""BLAS threads for many small dense problems.

Eigenvalues and products of matrices of a few hundred rows gain nothing from BLAS threads, and on a busy
machine OpenBLAS's threads spin against each other: an eigenvalue problem of order 126 took 0.92 s with
the default threads beside another busy process and 0.017 s with one. Code that does many such small
operations runs under :func:`blas_threads`, and so does the benchmark's simulation (its block products
are (1.1M/64 x 64) by (64 x 64): 1.5-2.2 s with one thread on the loaded 2-core machine, 2-3x longer
with two).

The interior-point solver runs under it too: its BLAS calls are small (power sums over the grid points, a
dense LU of a few dozen unknowns) while its cone work runs in numba kernels on their own threads, and
OpenBLAS's threads made small calls 3-10x slower on the 2-core test machine (a (86400 x 38) @ (38 x 2)
product: 21 ms with 2 threads, 2.2 ms with 1) and, spinning after a call, took the core the kernels'
second thread needed (a kernel of 0.5 ms took 5-8 ms).

Only the BLAS libraries are limited (``user_api="blas"``), never OpenMP, which numba's kernels may use.

Finding the loaded libraries reads the process's map of shared objects (1.3 ms a call: a quarter of the
stability check of a drive), so the controller that found them is kept and found again only when modules
were imported since (a new BLAS is loaded by an import).
"""

from __future__ import annotations

import functools
import sys

from threadpoolctl import ThreadpoolController

_controller: tuple[int, ThreadpoolController] | None = None


def _libraries() -> ThreadpoolController:
    global _controller
    n = len(sys.modules)
    if _controller is None or _controller[0] != n:
        _controller = (n, ThreadpoolController())
    return _controller[1]


def blas_threads(n: int = 1):
    """A context in which every loaded BLAS (numpy's and scipy's OpenBLAS) uses ``n`` threads."""
    return _libraries().limit(limits=n, user_api="blas")


def one_blas_thread(func):
    """``func`` run under :func:`blas_threads` (one thread): for a whole design, whose products are of a few
    dozen rows by the grid, and which is then the same whatever the BLAS's thread count (with 2 OpenBLAS
    threads outside the solver the paper preset's last objective moved by 2.3e-9 relative)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with blas_threads():
            return func(*args, **kwargs)

    return wrapper
