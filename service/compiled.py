"""Compiled loops for the hot path: numba's ``njit``, or numpy's per-sample code where it is turned off.

The loops compiled here are recursions that numpy cannot run for a block at once (each sample needs the
one before). They are written as plain Python over arrays, with the operations of the numpy code they
stand for in the same order (no fastmath: no fused multiply-adds, no reassociation), so compiled or not
they give that code's numbers bit for bit. numba is imported, and a loop compiled, on the loop's first
call in a process (a process that never runs the chain never loads it); the compiled code is cached
beside its module (``__pycache__``), so a later process loads it (~0.4 s) instead of compiling it
(seconds).

numba costs a process ~160 MB of memory once it has loaded its loops (its compiler and type system,
measured). ``DIGITACT_COMPILED=0`` in the environment turns the loops off: numba is then never imported,
and the chain runs the per-sample numpy code the loops stand for (the same numbers, more CPU per sample).
"""

import importlib.util
import os
import threading
from collections.abc import Callable

__all__ = ["COMPILED", "compiled", "fma", "warm_up", "warms_up"]

COMPILED = os.environ.get("DIGITACT_COMPILED", "1").strip() != "0" and importlib.util.find_spec("numba") is not None
"""Whether the loops run compiled (numba installed and not turned off by ``DIGITACT_COMPILED=0``)."""


class _Compiled:
    """A loop compiled by numba on its first call (numba imported then, not with this module), for one
    signature: arrays of any layout, so a strided view and a contiguous array share the compiled code
    and ``warm_up`` calls compile (or load) the only version a stream will use."""

    def __init__(self, function: Callable, signature: str) -> None:
        self.py_func = function
        self.__name__ = function.__name__
        self.__doc__ = function.__doc__
        self._signature = signature
        self._dispatcher: Callable | None = None

    def __call__(self, *args):
        dispatcher = self._dispatcher
        if dispatcher is None:
            from numba import njit

            _register_fma()

            # error_model="numpy": a division by zero gives inf or NaN, as numpy's do.
            options = {"cache": True, "nogil": True, "error_model": "numpy"}
            dispatcher = self._dispatcher = njit(self._signature, **options)(self.py_func)
        return dispatcher(*args)


def compiled(signature: str, *, fallback: Callable | None = None) -> Callable[[Callable], Callable]:
    """A decorator: the function compiled by numba for ``signature`` (numba's notation, e.g.
    ``"void(float64[:], float64)"``; ``[:]`` takes any layout) on its first call; when the loops are
    off, ``fallback`` (the numpy code it stands for) or the function itself. The plain function stays
    reachable as ``.py_func`` either way (tests compare the two)."""

    def decorate(function: Callable) -> Callable:
        if not COMPILED:
            chosen = fallback or function
            chosen.py_func = function
            return chosen
        return _Compiled(function, signature)

    return decorate


_warm_ups: list[Callable[[], None]] = []
_warm_lock = threading.Lock()


def warms_up(function: Callable[[], None]) -> Callable[[], None]:
    """A decorator: ``function`` (no arguments) calls its module's compiled loops once, so ``warm_up``
    compiles them (or loads them from numba's cache). Returns it unchanged."""
    _warm_ups.append(function)
    return function


def warm_up() -> None:
    """Compiles (or loads) every compiled loop of the modules imported so far, each module's once per
    process: a server does it at startup, not on a robot's first block (a first compile takes seconds).
    Nothing with the loops off."""
    if not COMPILED:
        return
    with _warm_lock:
        while _warm_ups:
            _warm_ups.pop(0)()


def fma(a: float, b: float, c: float) -> float:
    """a·b + c rounded once (IEEE 754's fused multiply-add), as BLAS kernels accumulate a product's terms.
    Compiled, the processor's instruction (LLVM's ``llvm.fma``); in plain Python, exact rationals rounded
    once (slow: for tests of a loop's plain form)."""
    from fractions import Fraction

    return float(Fraction(a) * Fraction(b) + Fraction(c))


_fma_registered = False


def _register_fma() -> None:
    """Teaches numba ``fma`` (once, when the first loop compiles): a call to LLVM's fused multiply-add."""
    global _fma_registered
    if _fma_registered:
        return
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic, overload

    @intrinsic
    def _llvm_fma(typingctx, a, b, c):
        signature = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, sig, args):
            double = ir.DoubleType()
            function_type = ir.FunctionType(double, [double, double, double])
            function = builder.module.declare_intrinsic("llvm.fma", [double], function_type)
            return builder.call(function, args)

        return signature, codegen

    @overload(fma)
    def _fma_overload(a, b, c):
        return lambda a, b, c: _llvm_fma(float(a), float(b), float(c))

    _fma_registered = True
