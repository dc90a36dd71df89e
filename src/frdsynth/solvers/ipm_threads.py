"""Run a block with single-threaded OpenBLAS (numpy's and scipy's copies).

The interior-point iteration is a long sequence of small and medium BLAS calls (matrix-vector products
over the cone data, SYRK on cache-sized chunks, a dense LU of a few dozen unknowns). On the 2-core test
machine, OpenBLAS's threading made those calls 3-10x slower (a (86400 x 38) @ (38 x 2) product: 21 ms
with 2 threads, 2.2 ms with 1), and the chunked SYRK gains nothing from a second thread. Without
threadpoolctl installed, the thread count is set through the libraries' own entry points, found among
the shared objects already loaded; if none is found this is a no-op.
"""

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
