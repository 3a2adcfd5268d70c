"""One kernel body, two compiled versions: serial and over numba threads.

A kernel written with ``prange`` runs it as a plain ``range`` under ``njit``; :func:`parallel_twin`
compiles a renamed copy of the same Python function with ``parallel=True`` (its own numba cache
entry), so the serial and threaded versions cannot drift apart.
"""

from __future__ import annotations

import types

from numba import njit


def parallel_twin(kernel, name: str):
    """``kernel`` (an ``njit`` dispatcher) compiled again with ``parallel=True`` under ``name``."""
    fn = kernel.py_func
    g = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    g.__qualname__ = name
    g.__doc__ = fn.__doc__
    return njit(cache=True, parallel=True)(g)
