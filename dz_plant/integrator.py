"""Fixed-step integration with the input held between samples, and delay history buffers.

The plant samples at ``fs`` (2 kHz by default) and holds the command over each period (zero-order
hold). :func:`rk4_step` advances one period with ``substeps`` classical RK4 steps. Delayed terms
read the state at ``t - tau`` from a :class:`DelayBuffer`, which stores the state and its
derivative at every substep and interpolates with cubic Hermite polynomials between them, so
reads at RK4 stage times (half steps) keep fourth-order accuracy; at grid times the read is the
stored value itself.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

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
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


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
        # Keep enough samples to cover [t - tau - h, t] plus margin for stage times.
        self._capacity = int(np.ceil(tau / h)) + 4
        shape = (self._capacity,) + np.shape(x0)
        self._x = np.zeros(shape)
        self._dx = np.zeros(shape)
        self._x0 = np.array(x0, dtype=float)
        self._t0 = float(t0)
        self._count = 0  # samples stored so far; sample i is at t0 + i h

    def push(self, x: NDArray[np.float64], dx: NDArray[np.float64]) -> None:
        """Store the state and its derivative at the next grid time ``t0 + count h``."""
        i = self._count % self._capacity
        self._x[i] = x
        self._dx[i] = dx
        self._count += 1

    def _sample(self, k: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if k >= self._count or k < self._count - self._capacity:
            raise IndexError(f'delay buffer sample {k} is not held (have {self._count})')
        i = k % self._capacity
        return self._x[i], self._dx[i]

    def read(self, t: float) -> NDArray[np.float64]:
        """State at ``t - tau``: constant initial history before ``t0``, else interpolated."""
        s = (t - self.tau - self._t0) / self.h
        if s <= 0.0:
            return self._x0
        k = int(np.floor(s + 1e-9))
        frac = s - k
        if frac < 1e-9:
            return self._sample(k)[0].copy()
        x_a, d_a = self._sample(k)
        x_b, d_b = self._sample(k + 1)
        # Cubic Hermite basis on [0, 1].
        f2, f3 = frac * frac, frac * frac * frac
        h00 = 2 * f3 - 3 * f2 + 1
        h10 = f3 - 2 * f2 + frac
        h01 = -2 * f3 + 3 * f2
        h11 = f3 - f2
        return h00 * x_a + h10 * self.h * d_a + h01 * x_b + h11 * self.h * d_b
