"""Optional compilation of the scalar muscle kernels.

The muscle library needs only NumPy and SciPy. When numba is installed, the scalar
kernels (one muscle, plain floats) are compiled with ``numba.njit`` so that the
simulation engine can call them from its compiled stepping loop; without numba they
run as ordinary Python functions with identical semantics.
"""

from __future__ import annotations

from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

try:  # pragma: no cover - exercised by whichever environment runs the tests
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

HAVE_NUMBA = _numba is not None


def kernel(fn: F) -> F:
    """Compile ``fn`` with numba (cached, GIL-free) when numba is available."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, fastmath=False)(fn)  # type: ignore[return-value]
