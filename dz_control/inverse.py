"""Inverse dead-zones: none, non-smooth (paper 000 eq. 17), smooth (paper 002 eqs. 4-6).

All take the desired actuator effort ``u`` (N m or N) and the dead-zone *estimates*
``m_p, b_p, m_n, b_n`` (which may differ from the plant's truth) and return the amplifier voltage
(V). Vectorized over ``u``.

Erratum (SPEC section 1): paper 002 prints ``2 b_n / pi`` in the negative branch of the smooth
inverse. With ``b_n < 0`` that sends small negative demands to positive voltages; we use
``2 |b_n| / pi``, the form for which ``SI -> NSI`` pointwise as ``k_dz -> inf`` (``u != 0``) and
``SI(0) = 0``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_control.kernels import inverse as _k
from dz_control.kernels.inverse import INVERSE_IDS
from dz_plant.errors import ParameterError
from dz_plant.kernels.jit import lazy_ufunc

__all__ = ['INVERSE_KINDS', 'DeadZoneEstimate', 'apply_inverse', 'nonsmooth_inverse',
           'smooth_inverse']

#: Valid values of the controller's ``inverse`` parameter.
INVERSE_KINDS = tuple(INVERSE_IDS)


@dataclass(frozen=True)
class DeadZoneEstimate:
    """The controller's estimate of the dead-zone (``deadzone.*`` controller parameters)."""

    m_p: float = 36.65
    b_p: float = 0.082
    m_n: float = 38.54
    b_n: float = -0.063

    def __post_init__(self) -> None:
        for name in ('m_p', 'm_n'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise ParameterError(f'deadzone.{name} must be > 0, got {value}')
        if not (np.isfinite(self.b_p) and self.b_p >= 0.0):
            raise ParameterError(f'deadzone.b_p must be >= 0, got {self.b_p}')
        if not (np.isfinite(self.b_n) and self.b_n <= 0.0):
            raise ParameterError(f'deadzone.b_n must be <= 0, got {self.b_n}')


def nonsmooth_inverse(u: ArrayLike, m_p: float, b_p: float, m_n: float,
                      b_n: float) -> NDArray[np.float64]:
    """``NSI(u) = u/m_p + b_p`` (u > 0), ``0`` (u = 0), ``u/m_n + b_n`` (u < 0); volts
    (the kernel :func:`dz_control.kernels.inverse.nonsmooth_inverse`, broadcast)."""
    return _nonsmooth(u, m_p, b_p, m_n, b_n)


def smooth_inverse(u: ArrayLike, m_p: float, b_p: float, m_n: float, b_n: float,
                   k_dz: float) -> NDArray[np.float64]:
    """``SI(u) = (2 b_p/pi) atan(k_dz u) + u/m_p`` (u >= 0), ``(2|b_n|/pi) atan(k_dz u) + u/m_n``
    (the kernel :func:`dz_control.kernels.inverse.smooth_inverse`, broadcast).

    Args:
        u: Desired effort (N m).
        m_p, b_p, m_n, b_n: Dead-zone estimates.
        k_dz: Shape gain (1/(N m)), > 0; larger is closer to the non-smooth inverse.
    """
    return _smooth(u, m_p, b_p, m_n, b_n, k_dz)


def apply_inverse(kind: str, u: ArrayLike, estimate: DeadZoneEstimate,
                  k_dz: float = 1.0) -> NDArray[np.float64]:
    """Map the desired effort ``u`` to a voltage with the inverse ``kind``.

    ``none`` is "no dead-zone compensation": the band is not compensated, but the demand is still
    scaled from effort to volts by the estimated slopes (``u/m_p`` or ``u/m_n``, i.e. the
    non-smooth inverse with zero breakpoints). Paper 002 writes "u with no compensation"; sending
    ``u`` in N m unscaled as volts would give C1 a 37x larger loop gain than C2-C4, so the
    comparison would no longer isolate the compensation. This is our reading; it is tested.
    """
    if kind not in INVERSE_IDS:
        raise ParameterError(f'inverse must be one of {", ".join(INVERSE_KINDS)}; got {kind!r}')
    e = estimate
    return _apply(INVERSE_IDS[kind], u, e.m_p, e.b_p, e.m_n, e.b_n, k_dz)


@lazy_ufunc(['float64(float64, float64, float64, float64, float64)'])
def _nonsmooth(u: float, m_p: float, b_p: float, m_n: float, b_n: float) -> float:
    return _k.nonsmooth_inverse(u, m_p, b_p, m_n, b_n)


@lazy_ufunc(['float64(float64, float64, float64, float64, float64, float64)'])
def _smooth(u: float, m_p: float, b_p: float, m_n: float, b_n: float, k_dz: float) -> float:
    return _k.smooth_inverse(u, m_p, b_p, m_n, b_n, k_dz)


@lazy_ufunc(['float64(int64, float64, float64, float64, float64, float64, float64)'])
def _apply(kind: int, u: float, m_p: float, b_p: float, m_n: float, b_n: float,
           k_dz: float) -> float:
    return _k.apply_inverse(kind, u, m_p, b_p, m_n, b_n, k_dz)
