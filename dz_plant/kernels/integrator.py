"""Integrator kernels: the classical RK4 combination and the delay history ring.

The history holds ``x`` and ``x'`` on the substep grid ``t0 + i h`` in a ring of ``cap`` rows,
so ``x(t - tau)`` is a cubic Hermite interpolation between two stored samples (exact on the grid),
and the constant initial function ``x0`` before ``t0`` (paper 001's examples).
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import inline_kernel, kernel

__all__ = ['HISTORY_EPS', 'history_capacity', 'history_push', 'history_read', 'rk4_combine',
           'rk4_next', 'rk4_point', 'rk4_stage']

#: Grid-snapping tolerance of :func:`history_read`, in substeps.
HISTORY_EPS = 1e-9


def history_capacity(tau: float, h: float) -> int:
    """Rows the ring needs to cover ``[t - tau - h, t]`` with a margin for the stage times."""
    return int(np.ceil(tau / h)) + 4


@inline_kernel
def rk4_point(x: float, c: float, k: float) -> float:
    """``x + c k`` (``c`` is ``h/2`` or ``h``): one component of the state at an RK4 stage."""
    return x + c * k


@inline_kernel
def rk4_next(x: float, h: float, k1: float, k2: float, k3: float, k4: float) -> float:
    """``x + h/6 (k1 + 2 k2 + 2 k3 + k4)``: one component of the classical RK4 step."""
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@inline_kernel
def rk4_stage(x: np.ndarray, c: float, k: np.ndarray, out: np.ndarray) -> None:
    """:func:`rk4_point` over arrays: ``out = x + c k``."""
    for i in range(x.shape[0]):
        out[i] = rk4_point(x[i], c, k[i])


@inline_kernel
def rk4_combine(x: np.ndarray, h: float, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray,
                k4: np.ndarray, out: np.ndarray) -> None:
    """:func:`rk4_next` over arrays: the classical RK4 step from the four slopes."""
    for i in range(x.shape[0]):
        out[i] = rk4_next(x[i], h, k1[i], k2[i], k3[i], k4[i])


@kernel
def history_push(hx: np.ndarray, hdx: np.ndarray, count: int, x: np.ndarray,
                 dx: np.ndarray) -> int:
    """Store ``x`` and ``x'`` at grid time ``t0 + count h``; returns the new count."""
    i = count % hx.shape[0]
    hx[i, :] = x
    hdx[i, :] = dx
    return count + 1


@kernel
def history_read(t: float, tau: float, h: float, t0: float, x0: np.ndarray, hx: np.ndarray,
                 hdx: np.ndarray, count: int, out: np.ndarray) -> bool:
    """``out = x(t - tau)``; ``False`` when the sample needed is no longer (or not yet) held."""
    cap = hx.shape[0]
    s = (t - tau - t0) / h
    if s <= 0.0:
        out[:] = x0
        return True
    k = int(math.floor(s + HISTORY_EPS))
    frac = s - k
    if k >= count or k < count - cap:
        return False
    a = k % cap
    if frac < HISTORY_EPS:
        out[:] = hx[a]
        return True
    if k + 1 >= count:
        return False
    b = (k + 1) % cap
    f2 = frac * frac
    f3 = frac * frac * frac
    h00 = 2 * f3 - 3 * f2 + 1
    h10 = f3 - 2 * f2 + frac
    h01 = -2 * f3 + 3 * f2
    h11 = f3 - f2
    for i in range(out.shape[0]):
        out[i] = h00 * hx[a, i] + h10 * h * hdx[a, i] + h01 * hx[b, i] + h11 * h * hdx[b, i]
    return True
