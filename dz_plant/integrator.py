"""Integration helpers around the integrator kernels (:mod:`dz_plant.kernels.integrator`).

:func:`rk4_step` is the classical RK4 step for any Python right-hand side (the combination
arithmetic is the kernels'); :class:`DelayBuffer` is the delay history ring, for reading
``x(t - tau)`` by cubic Hermite interpolation between stored samples.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from dz_plant.kernels.integrator import (history_capacity, history_push, history_read,
                                         rk4_combine, rk4_stage)

__all__ = ['DelayBuffer', 'rk4_step']

Derivative = Callable[[float, NDArray[np.float64]], NDArray[np.float64]]


def rk4_step(f: Derivative, t: float, x: NDArray[np.float64], h: float) -> NDArray[np.float64]:
    """One classical Runge-Kutta step of ``x' = f(t, x)`` from ``t`` to ``t + h``.

    Args:
        f: Right-hand side, ``f(t, x) -> x'`` for ``x`` of shape ``(..., n)``.
        t: Start time (s).
        x: State at ``t``.
        h: Step (s).

    Returns:
        The state at ``t + h``.
    """
    x = np.asarray(x, dtype=float)
    flat = np.ascontiguousarray(x).ravel()

    def stage(c: float, k: NDArray[np.float64]) -> NDArray[np.float64]:
        y = np.empty_like(flat)
        rk4_stage(flat, c, np.ascontiguousarray(k, dtype=float).ravel(), y)
        return y.reshape(x.shape)

    k1 = np.asarray(f(t, x), dtype=float)
    k2 = np.asarray(f(t + 0.5 * h, stage(0.5 * h, k1)), dtype=float)
    k3 = np.asarray(f(t + 0.5 * h, stage(0.5 * h, k2)), dtype=float)
    k4 = np.asarray(f(t + h, stage(h, k3)), dtype=float)
    out = np.empty_like(flat)
    rk4_combine(flat, h, *(np.ascontiguousarray(k).ravel() for k in (k1, k2, k3, k4)), out)
    return out.reshape(x.shape)


class DelayBuffer:
    """History of a state trajectory on a uniform grid, for reading ``x(t - tau)``.

    Before the first stored sample the history is constant (the initial state), the usual
    initial function of the papers' time-delay examples.

    Args:
        tau: Delay (s), > 0.
        h: Grid step (s): the integration substep.
        x0: Initial state, shape ``(..., n)``; the constant initial history.
        t0: Time of ``x0`` (s).
    """

    def __init__(self, tau: float, h: float, x0: NDArray[np.float64], t0: float = 0.0) -> None:
        if not tau > 0.0:
            raise ValueError(f'delay must be > 0, got {tau}')
        self.tau = float(tau)
        self.h = float(h)
        # The interpolation is elementwise, so a state of any shape is stored flat.
        self._shape = np.shape(x0)
        self._x0 = np.array(x0, dtype=float).ravel()
        self._t0 = float(t0)
        cap = history_capacity(self.tau, self.h)
        self._x = np.zeros((cap, self._x0.size))
        self._dx = np.zeros((cap, self._x0.size))
        self._count = 0  # samples stored so far; sample i is at t0 + i h

    def push(self, x: NDArray[np.float64], dx: NDArray[np.float64]) -> None:
        """Store the state and its derivative at the next grid time ``t0 + count h``."""
        self._count = history_push(self._x, self._dx, self._count,
                                   np.asarray(x, dtype=float).ravel(),
                                   np.asarray(dx, dtype=float).ravel())

    def read(self, t: float) -> NDArray[np.float64]:
        """State at ``t - tau``: constant initial history before ``t0``, else interpolated.

        Raises:
            IndexError: when a sample needed was overwritten or is not stored yet.
        """
        out = np.empty_like(self._x0)
        if not history_read(float(t), self.tau, self.h, self._t0, self._x0, self._x, self._dx,
                            self._count, out):
            raise IndexError(f'delay buffer: x({t} - {self.tau}) is not held '
                             f'(have {self._count} samples)')
        return out.reshape(self._shape)
