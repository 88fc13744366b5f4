"""Optional compilation of the scalar muscle kernels, and where compiled kernels are cached.

The muscle library needs only NumPy and SciPy. When numba is installed, the scalar
kernels (one muscle, plain floats) are compiled with ``numba.njit`` so that the
simulation engine can call them from its compiled stepping loop; without numba they
run as ordinary Python functions with identical semantics.

Every kernel of the project (``kernel``) is cached on disk in the user's cache folder, keyed
by the content of the project's sources (``source_digest``), not by where they live:

    $FES_BENCH_CACHE_DIR/numba/<digest>/<package path>/     (if set), else
    $XDG_CACHE_HOME/fes-bench/numba/<digest>/...            (~/.cache, ~/Library/Caches, %LOCALAPPDATA%)

so a fresh clone, a second checkout or a reinstall of the same sources loads the kernels that
any of them compiled before, and an edit of any source file of the project (any file a kernel
may inline, a constant it reads included) selects a new folder: a kernel never runs stale
machine code. The folders of sources not used for a while are pruned (``prune``). numba's own
cache (``__pycache__`` next to the sources, keyed by the source file's path) is the fallback
when that folder is not writable, guarded by ``invalidate_stale_caches``.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

try:  # pragma: no cover - exercised by whichever environment runs the tests
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

HAVE_NUMBA = _numba is not None

#: The project's packages, side by side in one folder (a checkout or site-packages): their
#: ``.py`` files make up ``source_digest``.
PACKAGES = ("muscles", "arm_models", "fes_bench")
#: Environment variable naming the cache folder (``numba/<digest>`` is made inside it).
CACHE_DIR_ENV = "FES_BENCH_CACHE_DIR"
#: Digest folders kept besides the current one however old; older ones go after ``PRUNE_AGE_S``.
KEEP = 4
PRUNE_AGE_S = 3600.0

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_digest: str | None = None


def source_digest(root: str | None = None) -> str:
    """SHA-256 (hex, 20 characters) of every ``.py`` file of ``PACKAGES`` under ``root`` (the
    folder holding this package by default): relative paths and contents, so the same sources
    anywhere give the same digest."""
    global _digest
    if root is None and _digest is not None:
        return _digest
    base = _ROOT if root is None else root
    h = hashlib.sha256()
    for pkg in PACKAGES:
        top = os.path.join(base, pkg)
        found = []
        for d, subdirs, names in os.walk(top):
            subdirs[:] = sorted(s for s in subdirs if s != "__pycache__" and not s.startswith("."))
            found += [os.path.join(d, n) for n in names if n.endswith(".py")]
        for path in sorted(found):
            with open(path, "rb") as fh:
                data = fh.read()
            rel = os.path.relpath(path, base).replace(os.sep, "/")
            h.update(rel.encode() + b"\0" + str(len(data)).encode() + b"\0" + data)
    value = h.hexdigest()[:20]
    if root is None:
        _digest = value
    return value


def cache_root() -> str:
    """The folder holding ``numba/<digest>/`` (``FES_BENCH_CACHE_DIR``, else the user's cache
    folder's ``fes-bench``)."""
    explicit = os.environ.get(CACHE_DIR_ENV)
    if explicit:
        return os.path.abspath(os.path.expanduser(explicit))
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or os.path.expanduser("~/AppData/Local")
    elif sys.platform == "darwin":
        base = os.path.expanduser("~/Library/Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    return os.path.join(base, "fes-bench")


def kernel_cache_dir() -> str:
    """Where this process's sources cache their compiled kernels: ``cache_root()/numba/<digest>``."""
    return os.path.join(cache_root(), "numba", source_digest())


def prune(numba_dir: str, current: str, keep: int = KEEP, age_s: float = PRUNE_AGE_S) -> list[str]:
    """Remove digest folders of ``numba_dir`` other than ``current`` that are neither among the
    ``keep`` most recently used nor used within ``age_s`` seconds; returns the removed names.
    (A process still running on removed sources recompiles what it misses, nothing worse:
    numba re-creates a folder before saving into it.)"""
    import shutil

    try:
        entries = [e for e in os.scandir(numba_dir) if e.is_dir() and e.name != current]
    except OSError:
        return []
    entries.sort(key=lambda e: e.stat().st_mtime, reverse=True)
    now = time.time()
    removed = []
    for e in entries[keep:]:
        if now - e.stat().st_mtime > age_s:
            shutil.rmtree(e.path, ignore_errors=True)
            removed.append(e.name)
    return removed


_used: set[str] = set()


def _use(folder: str) -> None:
    """Mark ``folder`` (a digest folder) used now, pruning old siblings the first time a process
    creates it."""
    if folder in _used:
        return
    new = not os.path.isdir(folder)
    os.makedirs(folder, exist_ok=True)
    os.utime(folder)
    _used.add(folder)
    if new:
        prune(os.path.dirname(folder), os.path.basename(folder))


if HAVE_NUMBA:
    from numba.core import caching as _caching
    from numba.core import config as _config

    class ProjectCacheLocator(_caching._CacheLocator):
        """numba cache locator for the project's kernels: ``kernel_cache_dir()``, then the
        source file's folder relative to the project, with ``source_digest`` as the source
        stamp (numba's own stamp is the file's content alone, blind to the kernels it inlines)."""

        def __init__(self, py_func, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            rel = os.path.relpath(os.path.dirname(os.path.abspath(py_file)), _ROOT)
            self._digest_dir = kernel_cache_dir()
            self._cache_path = os.path.join(self._digest_dir, rel)

        def ensure_cache_path(self) -> None:
            _use(self._digest_dir)
            super().ensure_cache_path()

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            return source_digest()

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file):
            path = os.path.abspath(py_file)
            if not any(path.startswith(os.path.join(_ROOT, pkg) + os.sep) for pkg in PACKAGES):
                return None  # not the project's: numba's own locators
            try:
                self = cls(py_func, py_file)
                self.ensure_cache_path()
            except OSError:
                return None  # not writable: numba's own locators (in-tree, guarded below)
            return self

    #: numba's built-in locators, in its order (after ours); empty on a numba whose internals
    #: differ from these, which then caches the project's kernels in-tree as before.
    _DEFAULT_LOCATORS = ",".join(c.__name__ for c in getattr(getattr(_caching, "CacheImpl", None), "_locator_classes", ()))


def kernel(fn: F | None = None, *, parallel: bool = False):
    """Compile ``fn`` with numba (GIL-free; ``parallel`` for ``prange``), cached on disk in
    ``kernel_cache_dir()``, when numba is available; ``fn`` itself otherwise. ``@kernel`` or
    ``@kernel(parallel=True)``."""
    if fn is None:
        return lambda f: kernel(f, parallel=parallel)
    if _numba is None:
        return fn
    options = {"parallel": True} if parallel else {}
    # numba picks a function's cache locator when it is decorated, from this setting (empty:
    # its built-in list); set for this decoration only, so other code's caches are untouched.
    saved = getattr(_config, "CACHE_LOCATOR_CLASSES", None)
    if saved is not None and _DEFAULT_LOCATORS:
        _config.CACHE_LOCATOR_CLASSES = f"{__name__}.ProjectCacheLocator,{saved or _DEFAULT_LOCATORS}"
    try:
        return _numba.njit(cache=True, nogil=True, fastmath=False, **options)(fn)  # type: ignore[return-value]
    finally:
        if saved is not None:
            _config.CACHE_LOCATOR_CLASSES = saved


def inline_kernel(fn: F) -> F:
    """Compile ``fn`` with numba to be inlined into every compiled caller (``inline="always"``,
    not cached on its own: each caller's cache holds it). Inlined with constant arguments, its
    branches on them are pruned before typing, so a caller compiles only the branch it takes.
    ``fn`` itself without numba."""
    if _numba is None:
        return fn
    return _numba.njit(inline="always", nogil=True, fastmath=False)(fn)  # type: ignore[return-value]


def invalidate_stale_caches(cache_dirs: list[str], sources: list[str], prefix: str = "",
                            stamp_name: str = "numba-sources.sha256") -> None:
    """Drop numba's on-disk caches in ``cache_dirs`` when any of ``sources`` changed.

    numba re-validates a cached function only against its own file, not against the
    kernels it inlines from other modules; a fingerprint of every source involved (files, or
    directories meaning their ``.py`` files), kept next to the caches as ``stamp_name``, closes
    that gap. Only cache files whose name starts with ``prefix`` are dropped. (The project's
    kernels are cached in ``kernel_cache_dir()``; this guards numba's in-tree fallback.)
    """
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
    _here = os.path.dirname(os.path.abspath(__file__))
    invalidate_stale_caches([_here], [_here])
