"""Elementwise transcendental functions with the same bits on every x86-64 CPU.

numpy's float64 ``sin``, ``cos``, ``arcsin``, ``arccos``, ``arctan2``, ``exp``,
``log``, ``power`` ... dispatch on the CPU: on an AVX-512 machine they run SIMD
code (SVML-derived) whose last bit can differ from the C library's, on an AVX2
machine they call the C library. Code that defines a problem or a record uses
these instead: each calls Python's :mod:`math` (the C library) element by
element, so the result depends on the libm only, not on the SIMD path. The
basic arithmetic ufuncs (+, -, *, /, sqrt, abs, minimum, maximum) are exact
IEEE operations and need no replacement; neither do reductions with numpy's
fixed pairwise order (``np.sum``), but products with BLAS (``@``, ``np.dot``,
``np.linalg``) do (:func:`dot`, :func:`matvec`, :func:`norm`).

The functions take scalars or arrays and return float64 arrays (numpy's
semantics at the edges: NaN outside the domain, +-inf at the poles), a Python
float for a Python scalar. Cost: ~0.1 us per element (docs/performance.md).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["sin", "cos", "tan", "arcsin", "arccos", "arctan", "arctan2", "exp", "log", "power", "hypot",
           "norm", "dot", "matvec", "matmul"]


def _guard(fn, edge):
    """``fn`` with numpy's result where math raises (``edge(x...)``)."""

    def safe(*args):
        try:
            return fn(*args)
        except (ValueError, OverflowError):
            return edge(*args)

    return safe


def _nan(*args):
    return math.nan


def _log_edge(x):
    return -math.inf if x == 0.0 else math.nan


def _exp_edge(x):
    return math.inf


def _power_edge(x, y):
    with np.errstate(all="ignore"):
        return float(np.float64(x) ** np.float64(y))  # only for overflow/domain cases: inf, nan, 0


def _elementwise(fn, nargs: int):
    scalar = _guard(fn, {1: _nan, 2: _nan}[nargs]) if fn not in _EDGES else _guard(fn, _EDGES[fn])
    ufunc = np.frompyfunc(scalar, nargs, 1)

    def apply(*args):
        if all(isinstance(a, (float, int)) for a in args):
            return scalar(*(float(a) for a in args))
        arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in args))
        return ufunc(*arrays).astype(float) if arrays[0].ndim else np.float64(scalar(*(float(a) for a in arrays)))

    apply.__name__ = fn.__name__
    apply.__doc__ = f"``math.{fn.__name__}`` elementwise (numpy's edge values)."
    return apply


_EDGES = {math.log: _log_edge, math.exp: _exp_edge, math.pow: _power_edge}

sin = _elementwise(math.sin, 1)
cos = _elementwise(math.cos, 1)
tan = _elementwise(math.tan, 1)
arcsin = _elementwise(math.asin, 1)
arccos = _elementwise(math.acos, 1)
arctan = _elementwise(math.atan, 1)
arctan2 = _elementwise(math.atan2, 2)
exp = _elementwise(math.exp, 1)
log = _elementwise(math.log, 1)
power = _elementwise(math.pow, 2)
hypot = _elementwise(math.hypot, 2)


def dot(a, b) -> np.ndarray:
    """Sum over the last axis of a * b (broadcast), in numpy's fixed pairwise
    order: no BLAS, whose summation order and FMA use depend on the CPU."""
    return np.add.reduce(np.multiply(a, b), axis=-1)


def norm(v, axis: int = -1) -> np.ndarray:
    """Euclidean norm along ``axis`` without BLAS (``np.linalg.norm`` of a 1-D
    array calls BLAS ``dot``)."""
    v = np.asarray(v, dtype=float)
    return np.sqrt(np.add.reduce(v * v, axis=axis))


def matvec(m, v) -> np.ndarray:
    """``m @ v`` for a matrix (..., r, c) and vectors (..., c), without BLAS."""
    return dot(np.asarray(m, float), np.asarray(v, float)[..., None, :])


def matmul(a, b) -> np.ndarray:
    """``a @ b`` for matrices (..., r, k) and (..., k, c), without BLAS."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return dot(a[..., :, None, :], np.swapaxes(b, -1, -2)[..., None, :, :])
