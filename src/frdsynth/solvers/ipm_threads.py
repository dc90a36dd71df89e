"""Run a block with single-threaded OpenBLAS (numpy's and scipy's copies).

The interior-point iteration's BLAS calls are small (power sums over the grid points, a dense LU of a
few dozen unknowns); the cone work runs in the numba kernels on their own threads. OpenBLAS's threads
made small calls 3-10x slower on the 2-core test machine (a (86400 x 38) @ (38 x 2) product: 21 ms with
2 threads, 2.2 ms with 1), and, spinning after a call, they took the core the kernels' second thread
needed (a kernel that takes 0.5 ms took 5-8 ms). Without threadpoolctl installed, the thread count is
set through the libraries' own entry points, found among the shared objects already loaded; if none is
found this is a no-op."""

from __future__ import annotations

import contextlib
import ctypes

_NAMES = (
    ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
    ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
    ("openblas_set_num_threads", "openblas_get_num_threads"),
)
_cache: list | None = None


def _libraries() -> list:
    global _cache
    if _cache is None:
        _cache = []
        try:
            with open("/proc/self/maps") as fh:
                paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ln.rstrip().endswith(".so")})
        except OSError:
            paths = []
        for path in paths:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for set_name, get_name in _NAMES:
                if hasattr(lib, set_name) and hasattr(lib, get_name):
                    _cache.append((getattr(lib, set_name), getattr(lib, get_name)))
                    break
    return _cache


@contextlib.contextmanager
def blas_threads(n: int = 1):
    libs = _libraries()
    before = [get() for _, get in libs]
    for set_, _ in libs:
        set_(n)
    try:
        yield
    finally:
        for (set_, _), b in zip(libs, before):
            set_(b)
