"""Inverse dead-zone kernels: none, non-smooth (paper 000 eq. 17), smooth (paper 002 eqs. 4-6).

The desired effort ``u`` (N m or N) and the dead-zone *estimates* ``m_p, b_p, m_n, b_n``
(N m/V, V) give the amplifier voltage (V), as :mod:`dz_control.inverse` documents (including
the ``2 |b_n| / pi`` erratum of the smooth inverse, and ``none`` = the non-smooth inverse with
zero breakpoints: the demand is still scaled from effort to volts).

Inverse block (float64, shape ``(I_SIZE,)``)::

    [m_p (N m/V), b_p (V), m_n (N m/V), b_n (V), k_dz (1/(N m))]

the kind (:data:`INVERSE_IDS`) is passed separately.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import kernel

__all__ = ['INVERSE_IDS', 'I_BN', 'I_BP', 'I_KDZ', 'I_MN', 'I_MP', 'I_SIZE', 'NONE',
           'NONSMOOTH', 'SMOOTH', 'apply_inverse', 'apply_inverse_block', 'nonsmooth_inverse',
           'smooth_inverse']

#: Inverse kinds (``inverse``): none, non-smooth, smooth.
NONE = 0
NONSMOOTH = 1
SMOOTH = 2
INVERSE_IDS = {'none': NONE, 'nonsmooth': NONSMOOTH, 'smooth': SMOOTH}
# -- block layout ---------------------------------------------------------------------------
I_MP, I_BP, I_MN, I_BN, I_KDZ = range(5)
I_SIZE = 5


@kernel
def nonsmooth_inverse(u: float, m_p: float, b_p: float, m_n: float, b_n: float) -> float:
    """``NSI(u) = u/m_p + b_p`` (u > 0), ``0`` (u = 0 or NaN), ``u/m_n + b_n`` (u < 0); V."""
    if u > 0.0:
        return u / m_p + b_p
    if u < 0.0:
        return u / m_n + b_n
    return 0.0


@kernel
def smooth_inverse(u: float, m_p: float, b_p: float, m_n: float, b_n: float,
                   k_dz: float) -> float:
    """``SI(u) = (2 b_p/pi) atan(k_dz u) + u/m_p`` (u >= 0), ``(2|b_n|/pi) atan(k_dz u) +
    u/m_n`` (u < 0); V. ``k_dz`` (1/(N m)) > 0."""
    shaped = (2.0 / np.pi) * math.atan(k_dz * u)
    if u >= 0.0:
        return b_p * shaped + u / m_p
    return abs(b_n) * shaped + u / m_n


@kernel
def apply_inverse(kind: int, u: float, m_p: float, b_p: float, m_n: float, b_n: float,
                  k_dz: float) -> float:
    """The voltage (V) for effort ``u`` with the inverse ``kind`` (:data:`INVERSE_IDS`);
    NaN for an unknown kind."""
    if kind == NONE:
        return nonsmooth_inverse(u, m_p, 0.0, m_n, 0.0)
    if kind == NONSMOOTH:
        return nonsmooth_inverse(u, m_p, b_p, m_n, b_n)
    if kind == SMOOTH:
        return smooth_inverse(u, m_p, b_p, m_n, b_n, k_dz)
    return np.nan


@kernel
def apply_inverse_block(kind: int, u: float, blk: np.ndarray) -> float:
    """:func:`apply_inverse` with the estimates and ``k_dz`` from an inverse block."""
    return apply_inverse(kind, u, blk[I_MP], blk[I_BP], blk[I_MN], blk[I_BN], blk[I_KDZ])
