"""Time-delay kernels (paper 001): examples 1 (eq. 38) and 2 (eq. 40) with delay ``tau``.

Both take the state as scalars and ``x(t - tau)`` (``xd``, an array) read from the plant's
history ring. The fractional powers are real branches: ``x^(p/q) = sign(x)^p |x|^(p/q)`` for odd ``q``.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import inline_kernel

__all__ = ['DELAY1_PARAMS', 'DELAY2_PARAMS', 'delay_example_1_derivative',
           'delay_example_2_derivative', 'real_power']

DELAY1_PARAMS = ('delay_s', 'disturbance_amplitude')
DELAY2_PARAMS = ('delay_s', 'odd_even_powers')


@inline_kernel
def real_power(x: float, p: int, q: int) -> float:
    """Real-branch ``x^(p/q)`` for ``p >= 0`` and odd ``q > 0``: odd in ``x`` for odd ``p``."""
    magnitude = math.pow(abs(x), p / q)
    if p % 2:
        return np.sign(x) * magnitude
    return magnitude


@inline_kernel
def delay_example_1_derivative(t: float, eta: float, x1: float, x2: float, u: float,
                               xd: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """Eq. 38: ``eta' = -eta + x1/2``, ``x1' = x2 + x1(t-tau)^(5/3)``,
    ``x2' = u + x2^(7/5) + a sin t`` for ``x = [eta, x1, x2]`` (dimensionless)."""
    return (-eta + 0.5 * x1, x2 + real_power(xd[1], 5, 3),
            u + real_power(x2, 7, 5) + p[1] * math.sin(t))


@inline_kernel
def delay_example_2_derivative(t: float, eta: float, x1: float, x2: float, x3: float, u: float,
                               xd: np.ndarray,
                               p: np.ndarray) -> tuple[float, float, float, float]:
    """Eq. 40 for ``x = [eta, x1, x2, x3]``: ``eta' = -2 eta + eta x1/(1 + eta^2)``,
    ``x1' = x2 + x1^(1/3) x2(t-tau)^(2/3)``, ``x2' = x3 - 5 sin x1 - x2 + sin x1(t-tau)``,
    ``x3' = u + 10 x2 - 5 x3``; ``p[1] = 1`` reads ``x2^(2/3)`` as ``sign(x2)|x2|^(2/3)``."""
    x2_tau = xd[2]
    if p[1] != 0.0:
        x2_tau_pow = np.sign(x2_tau) * math.pow(abs(x2_tau), 2.0 / 3.0)
    else:
        x2_tau_pow = real_power(x2_tau, 2, 3)
    return (-2.0 * eta + eta * x1 / (1.0 + eta * eta), x2 + real_power(x1, 1, 3) * x2_tau_pow,
            x3 - 5.0 * math.sin(x1) - x2 + math.sin(xd[1]), u + 10.0 * x2 - 5.0 * x3)
