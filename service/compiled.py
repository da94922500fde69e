"""Compiled loops for the hot path: numba's ``njit``, or numpy's per-sample code where it is turned off.

The loops compiled here are recursions that numpy cannot run for a block at once (each sample needs the
one before). They are written as plain Python over arrays, with the operations of the numpy code they
stand for in the same order (no fastmath: no fused multiply-adds, no reassociation), so compiled or not
they give that code's numbers bit for bit. numba compiles a loop on its first call in a process (seconds)
and caches it beside its module (``__pycache__``); a later process loads it (~0.4 s).

numba costs a process ~160 MB of memory once it has loaded its loops (its compiler and type system,
measured). ``DIGITACT_COMPILED=0`` in the environment turns the loops off: numba is then never imported,
and the chain runs the per-sample numpy code the loops stand for (the same numbers, more CPU per sample).
"""

import os
from collections.abc import Callable

__all__ = ["COMPILED", "compiled"]

if os.environ.get("DIGITACT_COMPILED", "1").strip() == "0":
    njit = None
else:
    try:
        from numba import njit
    except ImportError:  # pragma: no cover - numba is a dependency; the numpy code keeps the numbers
        njit = None

COMPILED = njit is not None
"""Whether the loops run compiled (numba installed and not turned off by ``DIGITACT_COMPILED=0``)."""


def compiled(function: Callable | None = None, *, fallback: Callable | None = None) -> Callable:
    """``function`` compiled by numba (cached; a division by zero gives inf or NaN, as numpy's do); when
    the loops are off, ``fallback`` (the numpy code it stands for), or ``function`` itself. The plain
    function stays reachable as ``.py_func`` either way (tests compare the two)."""
    if function is None:
        return lambda f: compiled(f, fallback=fallback)
    if njit is None:
        chosen = fallback or function
        chosen.py_func = function
        return chosen
    return njit(cache=True, nogil=True, error_model="numpy")(function)
