"""PMSM kernel (paper 002): ``J w' = u - B w + T_un(theta, w) + T_d(t)``.

``T_un = -(T_c + (T_s - T_c) exp(-(w/w_s)^2)) tanh(w/w_eps) - A_cog sin(N_cog theta)``
(Coulomb + Stribeck friction with a smooth sign, cogging) and ``T_d = d_0 + d_1 sin(2 pi f_d t)``.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import inline_kernel

__all__ = ['PMSM_PARAMS', 'pmsm_derivative', 'pmsm_unstructured_torque']

#: Order of the PMSM parameter block (the fields of ``PMSMParams``; booleans as 0/1).
PMSM_PARAMS = ('inertia', 'damping', 'friction_enabled', 'coulomb_friction', 'static_friction',
               'stribeck_velocity', 'friction_smoothing_velocity', 'cogging_enabled',
               'cogging_amplitude', 'cogging_periods', 'disturbance_enabled',
               'disturbance_offset', 'disturbance_amplitude', 'disturbance_frequency_hz')


@inline_kernel
def pmsm_unstructured_torque(t: float, theta: float, omega: float, p: np.ndarray) -> float:
    """``T_un(theta, w) + T_d(t)`` (N m) for the parameter block ``p`` (:data:`PMSM_PARAMS`)."""
    torque = 0.0 * omega
    if p[2] != 0.0:
        r = omega / p[5]
        level = p[3] + (p[4] - p[3]) * math.exp(-(r * r))
        torque = torque - level * math.tanh(omega / p[6])
    if p[7] != 0.0:
        torque = torque - p[8] * math.sin(p[9] * theta)
    if p[10] != 0.0:
        torque = torque + p[11] + p[12] * math.sin(2.0 * math.pi * p[13] * t)
    return torque


@inline_kernel
def pmsm_derivative(t: float, theta: float, omega: float, u: float,
                    p: np.ndarray) -> tuple[float, float]:
    """``(theta', w')`` (rad/s, rad/s^2) at ``theta`` (rad), ``w`` (rad/s) under motor torque
    ``u`` (N m), for the parameter block ``p`` (:data:`PMSM_PARAMS`)."""
    return omega, (u - p[1] * omega + pmsm_unstructured_torque(t, theta, omega, p)) / p[0]
