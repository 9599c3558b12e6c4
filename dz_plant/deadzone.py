"""Non-symmetric, optionally time-varying actuator dead-zone (SPEC section 1).

One convention everywhere: slopes ``m_p > 0``, ``m_n > 0``; signed breakpoints ``b_p`` (right) and
``b_n`` (left), ``b_p > 0 > b_n`` for a static band. For an input ``v`` (amplifier voltage, V) the
output (torque N m, or force N for the cart) is::

    DZ(v) = m_p (v - b_p)   if v >= b_p
          = 0               if b_n < v < b_p
          = m_n (v - b_n)   if v <= b_n

Time variation (paper 001) is sinusoidal in each parameter::

    b_p(t) = b_p + b_p_amp sin(omega t + phase), b_n(t) = b_n + b_n_amp sin(omega t + phase), ...

Paper 001 writes the left breakpoint as a positive magnitude ``b_l``; convert with
:func:`from_paper001` (``b_p = b_r``, ``b_n = -b_l``). Its example 2 moves the whole band
(``b_r = 0.5 + sin t`` goes negative), so a time-varying band only has to keep ``b_n(t) < b_p(t)``
and positive slopes; the static band must contain zero.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_plant.errors import ParameterError
from dz_plant.kernels import deadzone as _k
from dz_plant.kernels.deadzone import deadzone_at_rows, deadzone_parameters_rows
from dz_plant.kernels.jit import lazy_ufunc

__all__ = ['DeadZone', 'deadzone_output', 'from_paper001']


@lazy_ufunc(['float64(float64, float64, float64, float64, float64)'])
def _deadzone_ufunc(v: float, m_p: float, b_p: float, m_n: float, b_n: float) -> float:
    return _k.deadzone_output(v, m_p, b_p, m_n, b_n)


def deadzone_output(v: ArrayLike, m_p: ArrayLike, b_p: ArrayLike, m_n: ArrayLike,
                    b_n: ArrayLike) -> NDArray[np.float64]:
    """Evaluate ``DZ(v)`` elementwise with broadcasting (the kernel
    :func:`dz_plant.kernels.deadzone.deadzone_output` on each element).

    Args:
        v: Input (V).
        m_p: Right slope (output units per V), > 0.
        b_p: Right breakpoint (V).
        m_n: Left slope (output units per V), > 0.
        b_n: Left breakpoint (V), ``b_n < b_p``.

    Returns:
        The dead-zone output, same broadcast shape as the inputs.
    """
    return _deadzone_ufunc(v, m_p, b_p, m_n, b_n)


@dataclass(frozen=True)
class DeadZone:
    """A dead-zone ``DZ(v, t)`` with static parameters plus optional sinusoidal variation.

    Attributes:
        m_p: Right slope (N m/V or N/V), > 0.
        b_p: Right breakpoint (V).
        m_n: Left slope, > 0.
        b_n: Left breakpoint (V).
        m_p_amp: Amplitude of the sinusoidal variation of ``m_p``.
        b_p_amp: Amplitude of the variation of ``b_p`` (V).
        m_n_amp: Amplitude of the variation of ``m_n``.
        b_n_amp: Amplitude of the variation of ``b_n`` (V).
        omega: Angular frequency of the variation (rad/s).
        phase: Phase of the variation (rad).
    """

    m_p: float
    b_p: float
    m_n: float
    b_n: float
    m_p_amp: float = 0.0
    b_p_amp: float = 0.0
    m_n_amp: float = 0.0
    b_n_amp: float = 0.0
    omega: float = 1.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ParameterError(f'deadzone.{f.name} must be finite, got {value!r}')
        if self.m_p - abs(self.m_p_amp) <= 0.0:
            raise ParameterError(
                f'deadzone.m_p must stay > 0 (m_p={self.m_p}, m_p_amp={self.m_p_amp})')
        if self.m_n - abs(self.m_n_amp) <= 0.0:
            raise ParameterError(
                f'deadzone.m_n must stay > 0 (m_n={self.m_n}, m_n_amp={self.m_n_amp})')
        if self.time_varying:
            # Worst case of b_p(t) - b_n(t) = (b_p - b_n) + (b_p_amp - b_n_amp) sin(...).
            if (self.b_p - self.b_n) - abs(self.b_p_amp - self.b_n_amp) <= 0.0:
                raise ParameterError(
                    'deadzone.b_n must stay below deadzone.b_p at all times '
                    f'(b_p={self.b_p}, b_n={self.b_n}, b_p_amp={self.b_p_amp}, '
                    f'b_n_amp={self.b_n_amp})')
        else:
            if self.b_p <= 0.0:
                raise ParameterError(f'deadzone.b_p must be > 0, got {self.b_p}')
            if self.b_n >= 0.0:
                raise ParameterError(f'deadzone.b_n must be < 0, got {self.b_n}')
        if self.time_varying and not self.omega > 0.0:
            raise ParameterError(f'deadzone.omega must be > 0, got {self.omega}')

    @property
    def time_varying(self) -> bool:
        """True when any parameter has a non-zero variation amplitude."""
        return any(a != 0.0 for a in (self.m_p_amp, self.b_p_amp, self.m_n_amp, self.b_n_amp))

    def block(self) -> NDArray[np.float64]:
        """The kernels' parameter block (:data:`dz_plant.kernels.deadzone.DZ_SIZE` floats)."""
        return np.array([self.m_p, self.b_p, self.m_n, self.b_n, self.m_p_amp, self.b_p_amp,
                         self.m_n_amp, self.b_n_amp, self.omega, self.phase,
                         1.0 if self.time_varying else 0.0])

    def parameters_at(self, t: ArrayLike = 0.0) -> tuple[NDArray[np.float64], ...]:
        """Return ``(m_p, b_p, m_n, b_n)`` at time ``t`` (s), shaped like ``t``."""
        t = np.asarray(t, dtype=float)
        out = np.empty((4, t.size))
        deadzone_parameters_rows(t.ravel(), self.block(), out)
        return tuple(row.reshape(t.shape) for row in out)

    def __call__(self, v: ArrayLike, t: ArrayLike = 0.0) -> NDArray[np.float64]:
        """Dead-zone output for input ``v`` (V) at time ``t`` (s), broadcast over both."""
        v, t = np.broadcast_arrays(np.asarray(v, dtype=float), np.asarray(t, dtype=float))
        out = np.empty(v.size)
        deadzone_at_rows(np.ascontiguousarray(v).ravel(), np.ascontiguousarray(t).ravel(),
                         self.block(), out)
        return out.reshape(v.shape)

    def bounds(self) -> tuple[float, float, float]:
        """Return ``(m_min, b_p_max, b_n_min)`` over all times (paper 001, Assumption 2)."""
        return (min(self.m_p - abs(self.m_p_amp), self.m_n - abs(self.m_n_amp)),
                self.b_p + abs(self.b_p_amp), self.b_n - abs(self.b_n_amp))


def from_paper001(m: float, b_r: float, b_l: float, b_r_amp: float = 0.0,
                  b_l_amp: float = 0.0, omega: float = 1.0) -> DeadZone:
    """Build a :class:`DeadZone` from paper 001's notation.

    Paper 001 writes ``DZ(v) = m (v - b_r(t))`` for ``v >= b_r(t)`` and ``m (v + b_l(t))`` for
    ``v <= -b_l(t)``, with ``b_r(t) = b_r + b_r_amp sin(omega t)`` and
    ``b_l(t) = b_l + b_l_amp sin(omega t)``. So ``b_p = b_r`` and ``b_n = -b_l``.
    """
    return DeadZone(m_p=m, b_p=b_r, m_n=m, b_n=-b_l, b_p_amp=b_r_amp, b_n_amp=-b_l_amp,
                    omega=omega)
