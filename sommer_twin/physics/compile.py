"""One place that decides how the physics kernels are compiled.

``error_model='numpy'`` lets float division follow IEEE rules (inf/NaN, caught by the
integrator's finiteness check) instead of a Python-style zero check on every division,
which costs ~10 % of a stepping kernel.

On-disk cache
-------------
Every kernel is a module-level function compiled with numba's on-disk cache, so a new
process (a CLI call, a node, a Dask worker) loads the machine code instead of
compiling it (numba cannot cache closures, which is why the stepping kernels of
:mod:`.integrator` are module-level functions that dispatch on a model id).

Numba keys a cache entry on the content hash of the file that defines the function
only.  A kernel that calls kernels of *other* files (the integrator calls every
structure's ``derivative`` and the motor's circuit) would then keep running stale
machine code after one of those files changed.  ``kernel(depends=(module, ...))``
closes that hole: the cache stamp of such a kernel is the hash of its own file plus
the hashes of the files it depends on (and of this file, whose compile settings apply
to every kernel), so editing any of them recompiles it on the next use.

Where the cache lives is numba's rule: ``NUMBA_CACHE_DIR`` if set, else the package's
``__pycache__`` folders if writable, else the user-wide cache directory.
"""
from __future__ import annotations

import hashlib
import inspect
import os
from types import ModuleType

from numba import njit
from numba.core import caching

__all__ = ["kernel", "dependency_files"]

_THIS_FILE = os.path.abspath(__file__)


def _file_digest(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


class _DependencyStampMixin:
    """Locator mixin: the source stamp also covers the kernel's dependency files."""

    @classmethod
    def from_function(cls, py_func, py_file):
        self = super().from_function(py_func, py_file)
        if self is not None:
            self._dependencies = getattr(py_func, "_kernel_dependencies", ())
        return self

    def get_source_stamp(self):
        own = super().get_source_stamp()
        return own, tuple((os.path.basename(p), _file_digest(p)) for p in self._dependencies)


def _with_stamp(base):
    return type(f"Dependent{base.__name__}", (_DependencyStampMixin, base), {})


class _DependentImpl(caching.CompileResultCacheImpl):
    # numba's own search order (user-provided dir, in-tree __pycache__, user-wide)
    _locator_classes = [
        _with_stamp(caching.UserProvidedCacheLocator),
        _with_stamp(caching.InTreeCacheLocator),
        _with_stamp(caching.UserWideCacheLocator),
    ]


class _DependentCache(caching.FunctionCache):
    _impl_class = _DependentImpl


def dependency_files(modules) -> tuple[str, ...]:
    """Absolute source paths of ``modules`` (modules or paths) plus this file."""
    paths = []
    for m in modules:
        path = inspect.getfile(m) if isinstance(m, ModuleType) else str(m)
        paths.append(os.path.abspath(path))
    if _THIS_FILE not in paths:
        paths.append(_THIS_FILE)
    return tuple(paths)


def kernel(fn=None, *, cache: bool = True, depends=(), inline: str = "never"):
    """``numba.njit`` with the project's settings and a dependency-aware disk cache.

    Parameters
    ----------
    fn : function
        A module-level function (closures cannot be cached).
    cache : bool
        Keep the compiled code on disk between processes (default True).
    depends : sequence of modules or paths
        Source files whose kernels ``fn`` calls; their content is part of the cache
        stamp.  This file is always included.
    inline : {"never", "always"}
        numba IR-level inlining into the calling kernel (``"always"`` lets a caller's
        constant arguments specialise the body).
    """
    def wrap(f):
        dispatcher = njit(f, error_model="numpy", cache=False, inline=inline)
        if cache:
            if f.__closure__ is not None:
                raise TypeError(f"kernel {f.__qualname__} is a closure: numba cannot cache it")
            f._kernel_dependencies = dependency_files(depends)
            dispatcher._cache = _DependentCache(f)
        return dispatcher
    return wrap(fn) if fn is not None else wrap
