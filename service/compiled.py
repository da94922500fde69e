"""Compiled loops for the hot path: numba's ``njit`` where it is installed, else the plain function.

The loops compiled here are recursions that numpy cannot run for a block at once (each sample needs the
one before). They are written as plain Python over arrays, with the operations of the numpy code they
stand for in the same order (no fastmath: no fused multiply-adds, no reassociation), so compiled or not
they give that code's numbers bit for bit. numba compiles a loop on its first call in a process and
caches it beside its module (``__pycache__``); a later process loads it.
"""

from collections.abc import Callable

__all__ = ["COMPILED", "compiled"]

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; the plain loops keep the numbers
    njit = None

COMPILED = njit is not None
"""Whether the loops run compiled (numba) rather than as plain Python."""


def compiled(function: Callable) -> Callable:
    """``function`` compiled by numba (cached; a division by zero gives inf or NaN, as numpy's do), or
    ``function`` itself without numba. The plain function stays reachable as ``.py_func`` either way."""
    if njit is None:  # pragma: no cover
        function.py_func = function
        return function
    return njit(cache=True, nogil=True, error_model="numpy")(function)
