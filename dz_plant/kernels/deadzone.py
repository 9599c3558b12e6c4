"""Dead-zone kernels (SPEC 1): the actuator's ``DZ(v)``, constant or time-varying.

``DZ(v) = m_p (v - b_p)`` for ``v >= b_p``, ``m_n (v - b_n)`` for ``v <= b_n``, 0 between.
Time-varying (paper 001): every parameter ``a(t) = a + a_amp sin(omega t + phase)``.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import inline_kernel, kernel

__all__ = ['DZ_SIZE', 'deadzone_at', 'deadzone_at_rows', 'deadzone_output', 'deadzone_parameters',
           'deadzone_parameters_rows']

#: Layout of a dead-zone parameter block: m_p, b_p, m_n, b_n, their four amplitudes, omega,
#: phase, and 1.0 when any amplitude is non-zero (time-varying), else 0.0.
DZ_SIZE = 11


@inline_kernel
def deadzone_output(v: float, m_p: float, b_p: float, m_n: float, b_n: float) -> float:
    """``DZ(v)`` (output units: N m, N or 1) for input ``v`` (V); ``b_n < b_p``."""
    if v >= b_p:
        return m_p * (v - b_p)
    if v <= b_n:
        return m_n * (v - b_n)
    return 0.0


@inline_kernel
def deadzone_parameters(t: float, dz: np.ndarray) -> tuple[float, float, float, float]:
    """``(m_p, b_p, m_n, b_n)`` at time ``t`` (s): ``a + a_amp sin(omega t + phase)`` each."""
    s = math.sin(dz[8] * t + dz[9])
    return dz[0] + dz[4] * s, dz[1] + dz[5] * s, dz[2] + dz[6] * s, dz[3] + dz[7] * s


@inline_kernel
def deadzone_at(v: float, t: float, dz: np.ndarray) -> float:
    """``DZ(v, t)`` for a parameter block ``dz`` (shape ``(DZ_SIZE,)``, see :data:`DZ_SIZE`)."""
    if dz[10] == 0.0:
        return deadzone_output(v, dz[0], dz[1], dz[2], dz[3])
    m_p, b_p, m_n, b_n = deadzone_parameters(t, dz)
    return deadzone_output(v, m_p, b_p, m_n, b_n)


@kernel
def deadzone_at_rows(v: np.ndarray, t: np.ndarray, dz: np.ndarray, out: np.ndarray) -> None:
    """:func:`deadzone_at` elementwise over flat arrays ``v`` and ``t`` of one length."""
    for i in range(v.shape[0]):
        out[i] = deadzone_at(v[i], t[i], dz)


@kernel
def deadzone_parameters_rows(t: np.ndarray, dz: np.ndarray, out: np.ndarray) -> None:
    """:func:`deadzone_parameters` for each ``t[i]`` into ``out[:, i]`` (shape ``(4, N)``)."""
    for i in range(t.shape[0]):
        out[0, i], out[1, i], out[2, i], out[3, i] = deadzone_parameters(t[i], dz)
