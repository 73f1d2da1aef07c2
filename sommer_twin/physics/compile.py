"""One place that decides how the physics kernels are compiled.

``error_model='numpy'`` lets float division follow IEEE rules (inf/NaN, caught by the
integrator's finiteness check) instead of a Python-style zero check on every division,
which costs ~10 % of a stepping kernel.  ``cache=True`` keeps compiled module-level
kernels on disk between processes; closures built by ``make_kernels`` are compiled
per process.
"""
from numba import njit

__all__ = ["kernel"]


def kernel(fn=None, *, cache=None):
    """``numba.njit`` with the project's settings."""
    def wrap(f):
        is_closure = f.__closure__ is not None
        use_cache = (not is_closure) if cache is None else cache
        return njit(f, error_model="numpy", cache=use_cache)
    return wrap(fn) if fn is not None else wrap
