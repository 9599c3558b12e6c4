"""The few NumPy and CPython primitives the control laws use, reproduced operation for operation.

The control kernels must give the NumPy implementation's results bit for bit where the C
library allows. These are the places where a plain numba expression would not:

* :func:`fma`: ``llvm.fma.f64``, one rounding for ``a * b + c``. NumPy's ``a @ b``,
  ``np.dot`` and ``np.linalg.norm`` on the controllers' short float64 vectors go to OpenBLAS
  ``ddot``, whose loop is ``s = fma(x_i, y_i, s)`` from ``s = 0`` (measured on this build for
  ``n = 3`` and ``n = 7``: every sample agrees with the fused sum, a third differ from the
  unfused one). Numba never contracts ``a * b + c`` on its own (no ``fastmath``), so the
  kernels call :func:`fma` exactly where NumPy's BLAS fuses.
* :func:`dot`, :func:`norm`: that ``ddot`` loop, and ``sqrt`` of it (``np.linalg.norm`` of a
  1-D real vector is ``sqrt(x.dot(x))``).
* :func:`pow_`: ``x ** y`` of Python floats is C ``pow(x, y)``. With a literal exponent LLVM
  folds ``pow(x, 2.0)`` to ``x * x``, which differs from glibc's ``pow`` in the last bit for
  about 0.1 % of inputs; callers pass the exponent as a run-time value (from a block) so that
  the call reaches ``pow``. (A NumPy *array* ``** 2`` is ``np.square``, i.e. ``x * x``.)
* :func:`np_sign`, :func:`np_minimum`, :func:`np_clip`: NumPy's NaN semantics (NaN in, NaN
  out) and ``np.sign(-0.0) = +0.0``.
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from dz_plant.kernels.jit import kernel

__all__ = ['dot', 'fma', 'norm', 'np_clip', 'np_minimum', 'np_sign', 'pow_']


@intrinsic
def _fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        f64 = ir.DoubleType()
        fn = builder.module.declare_intrinsic('llvm.fma', [f64], ir.FunctionType(f64, [f64] * 3))
        return builder.call(fn, args)

    return sig, codegen


@kernel
def fma(a: float, b: float, c: float) -> float:
    """``a * b + c`` with one rounding (IEEE 754 fusedMultiplyAdd)."""
    return _fma(a, b, c)


@kernel
def dot(x: np.ndarray, y: np.ndarray, n: int) -> float:
    """``sum_i x_i y_i`` over the first ``n`` entries as OpenBLAS ``ddot`` forms it for short
    vectors: ``s = fma(x_i, y_i, s)`` from ``s = 0``."""
    s = 0.0
    for i in range(n):
        s = _fma(x[i], y[i], s)
    return s


@kernel
def norm(x: np.ndarray, n: int) -> float:
    """``np.linalg.norm`` of the first ``n`` entries: ``sqrt(dot(x, x))``."""
    return math.sqrt(dot(x, x, n))


@kernel
def pow_(x: float, y: float) -> float:
    """C ``pow(x, y)``, as CPython's ``x ** y`` of floats (pass ``y`` as a run-time value)."""
    return math.pow(x, y)


@kernel
def np_sign(x: float) -> float:
    """``np.sign``: ``1.0``, ``-1.0``, ``0.0`` for both zeros, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x


@kernel
def np_minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats: NaN if either is NaN."""
    if a != a:
        return a
    if b != b:
        return b
    return b if b < a else a


@kernel
def np_clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of a float (``lo <= hi``): NaN stays NaN."""
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x
