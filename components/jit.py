"""numba kernels that compile (or load from numba's cache) on first use, not at import.

A graph's modules are imported by ``dataflow validate`` and by every worker before a run; numba
alone costs about 0.4 s to import.  So the math modules write ``from ..jit import njit`` instead
of ``from numba import njit``: the decorator only records the function.  The first call of any
recorded function of a module imports numba, turns every recorded function of that module into
a numba dispatcher (``numba.njit(*args, **kw)``, the same as the decorator would have done) and
puts the dispatchers in the module's namespace, so compiled code that calls another kernel finds
a dispatcher there, and ``module.kernel(...)`` afterwards calls numba directly.  A name imported
from another module (``from .vehicle_math import actuator_limit``) is resolved the same way
before its importer compiles.  ``intrinsic`` does the same for ``numba.extending.intrinsic``.

:func:`fma` is the fused multiply-add intrinsic the estimator and the flatness law share.
"""

from __future__ import annotations

import functools
import sys
import threading
from typing import Any, Callable

__all__ = ["njit", "intrinsic", "compile_module", "fma"]

_PENDING: dict[str, list[tuple[str, str, Callable, tuple, dict]]] = {}
_LOCK = threading.RLock()


class _Deferred:
    """Stands for a kernel until its module is compiled; calling it compiles the module."""

    def __init__(self, module: str, name: str, func: Callable):
        self.module, self.name = module, name
        functools.update_wrapper(self, func)

    def resolve(self) -> Any:
        compile_module(self.module)
        return vars(sys.modules[self.module])[self.name]

    def __call__(self, *args: Any, **kw: Any) -> Any:
        return self.resolve()(*args, **kw)


def _record(kind: str, func: Callable, args: tuple, kw: dict) -> _Deferred:
    with _LOCK:
        _PENDING.setdefault(func.__module__, []).append((kind, func.__name__, func, args, kw))
    return _Deferred(func.__module__, func.__name__, func)


def njit(*args: Any, **kw: Any):
    """``numba.njit`` on first use: ``@njit``, ``@njit(cache=True)``, ``@njit("sig", cache=True)``."""
    if len(args) == 1 and callable(args[0]) and not kw:
        return _record("njit", args[0], (), {})
    return lambda func: _record("njit", func, args, kw)


def intrinsic(func: Callable) -> _Deferred:
    """``numba.extending.intrinsic`` on first use."""
    return _record("intrinsic", func, (), {})


def compile_module(module: str) -> None:
    """Turn the recorded functions of ``module`` into numba objects (once)."""
    with _LOCK:
        items = _PENDING.pop(module, None)
        if items is None:
            return
        import numba
        from numba.extending import intrinsic as nb_intrinsic
        ns = vars(sys.modules[module])
        for name, value in list(ns.items()):   # kernels imported from elsewhere, first
            if isinstance(value, _Deferred) and value.module != module:
                ns[name] = value.resolve()
        # intrinsics and lazily typed kernels, then the ones with a signature (numba compiles
        # those at once, so what they call must be numba objects by then)
        for kind, name, func, args, kw in sorted(items, key=lambda it: (it[0] != "intrinsic", bool(it[3]))):
            ns[name] = nb_intrinsic(func) if kind == "intrinsic" else numba.njit(*args, **kw)(func)


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (llvm.fma: the FMA instruction, or libm's exact fma), inside
    compiled kernels."""
    from numba import types
    if not all(isinstance(t, types.Float) for t in (a, b, c)):
        return None
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen
