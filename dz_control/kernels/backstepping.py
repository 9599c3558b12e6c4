"""Backstepping robust stabilizer of paper 001 (:mod:`dz_control.controllers.backstepping`)::

    eps_i = 1 + (i - 1) Theta,   zeta_1 = x_1 - x_d,   zeta_i = x_i - alpha_{i-1},
    alpha_i = -g_i sign(zeta_i) |zeta_i|^(eps_{i+1}/eps_i)

and the control is ``alpha_n`` (the desired dead-zone output; the paper's input eq. 7 is the
non-smooth inverse applied after it).

Gains block (float64, shape ``(B_HEADER + n,)``)::

    [n, Theta (1), g_1 .. g_n (1)]

Signals (written to ``sig[0:n + 1]``): ``zeta_1 .. zeta_n`` and ``alpha`` (state units).
"""
from __future__ import annotations

import math

import numpy as np

from dz_control.kernels.npops import pow_
from dz_plant.kernels.jit import kernel

__all__ = ['B_HEADER', 'B_N', 'B_THETA', 'backstepping_law', 'backstepping_step', 'exponent',
           'odd_power']

# -- gains block ----------------------------------------------------------------------------
B_N, B_THETA = range(2)
B_HEADER = 2


@kernel
def exponent(i: int, theta: float) -> float:
    """``eps_{i+2}/eps_{i+1}`` (0-based ``i``) for ``eps_k = 1 + (k - 1) theta``, formed as
    ``exponents``: ``(1 + theta (i + 1)) / (1 + theta i)``."""
    return (1.0 + theta * float(i + 1)) / (1.0 + theta * float(i))


@kernel
def odd_power(z: float, r: float) -> float:
    """The odd extension ``sign(z) |z|^r`` (a real power for a ratio of odd integers)."""
    return math.copysign(pow_(abs(z), r), z)


@kernel
def backstepping_law(x: np.ndarray, x_d: float, g: np.ndarray, theta: float,
                     zeta: np.ndarray) -> float:
    """Virtual controls of eq. 6: ``zeta_1 .. zeta_n`` into ``zeta``; returns ``alpha_n``.

    Args:
        x: Measured states ``x_1 .. x_n``, at least ``n`` entries.
        x_d: Set point of ``x_1``.
        g: Gains ``g_1 .. g_n``, ``n = len(g)``.
        theta: ``Theta``.
        zeta: Receives ``zeta_1 .. zeta_n``.
    """
    alpha = 0.0
    for i in range(g.shape[0]):
        zeta[i] = (x[0] - x_d) if i == 0 else (x[i] - alpha)
        alpha = -g[i] * odd_power(zeta[i], exponent(i, theta))
    return alpha


@kernel
def backstepping_step(b: np.ndarray, position: np.ndarray, x_d: float, sig: np.ndarray) -> float:
    """``alpha_n`` from the joint positions ``x_1 .. x_n``; ``zeta_i`` and ``alpha`` into
    ``sig[0:n + 1]``."""
    n = int(b[B_N])
    alpha = backstepping_law(position, x_d, b[B_HEADER:B_HEADER + n], b[B_THETA], sig)
    sig[n] = alpha
    return alpha
