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


def invalidate_stale_caches(cache_dirs: list[str], sources: list[str], prefix: str = "",
                            stamp_name: str = "numba-sources.sha256") -> None:
    """Drop numba's on-disk caches in ``cache_dirs`` when any of ``sources`` changed.

    numba re-validates a cached function only against its own file, not against the
    kernels it inlines from other modules; a fingerprint of every source involved (files, or
    directories meaning their ``.py`` files), kept next to the caches as ``stamp_name``, closes
    that gap. Only cache files whose name starts with ``prefix`` are dropped.
    """
    import hashlib
    import os

    files: list[str] = []
    for src in sources:
        if os.path.isdir(src):
            files += [os.path.join(src, n) for n in sorted(os.listdir(src)) if n.endswith(".py")]
        else:
            files.append(src)
    digest = hashlib.sha256()
    for path in sorted(files):
        with open(path, "rb") as fh:
            digest.update(os.path.basename(path).encode() + b"\0" + fh.read())
    stamp = digest.hexdigest()
    for d in cache_dirs:
        cache = os.path.join(d, "__pycache__")
        path = os.path.join(cache, stamp_name)
        try:
            with open(path) as fh:
                if fh.read().strip() == stamp:
                    continue
        except OSError:
            pass
        try:
            os.makedirs(cache, exist_ok=True)
            for name in os.listdir(cache):
                if name.startswith(prefix) and name.endswith((".nbi", ".nbc")):
                    try:
                        os.remove(os.path.join(cache, name))
                    except OSError:
                        pass
            with open(path, "w") as fh:
                fh.write(stamp)
        except OSError:  # read-only install: numba then compiles in memory
            pass


if HAVE_NUMBA:
    import os as _os

    _here = _os.path.dirname(_os.path.abspath(__file__))
    invalidate_stale_caches([_here], [_here])
