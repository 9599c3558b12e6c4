"""Reference trajectories with analytic derivatives.

* :class:`MultiSine`: ``x_d(t) = offset + sum_i a_i sin(w_i t + phi_i)``; the PMSM default is paper
  002's ``0.27 + 0.1 sin(0.8 pi t - pi/2) + 0.09 sin(pi t - pi/2) + 0.08 sin(1.2 pi t - pi/2)`` rad.
* :class:`SetPoint`: a constant (the pendulum angle and the time-delay examples' origin).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dz_control.kernels.reference import MULTISINE, SETPOINT, reference_sample
from dz_plant.errors import ParameterError

__all__ = ['MultiSine', 'ReferenceSample', 'SetPoint', 'make_reference', 'reference_block']


@dataclass(frozen=True)
class ReferenceSample:
    """Desired position (rad, m or state units) and its first two time derivatives."""

    position: float
    velocity: float
    acceleration: float


@dataclass(frozen=True)
class MultiSine:
    """Sum of sines with analytic first and second derivatives.

    Attributes:
        offset: Constant term (rad).
        amplitudes: ``a_i`` (rad).
        frequencies: ``w_i`` (rad/s).
        phases: ``phi_i`` (rad).
    """

    offset: float = 0.27
    amplitudes: tuple[float, ...] = (0.1, 0.09, 0.08)
    frequencies: tuple[float, ...] = (0.8 * math.pi, math.pi, 1.2 * math.pi)
    phases: tuple[float, ...] = (-0.5 * math.pi, -0.5 * math.pi, -0.5 * math.pi)

    def __post_init__(self) -> None:
        n = len(self.amplitudes)
        if len(self.frequencies) != n or len(self.phases) != n:
            raise ParameterError(
                'reference.amplitudes, reference.frequencies and reference.phases must have the '
                f'same length (got {n}, {len(self.frequencies)}, {len(self.phases)})')
        for name in ('amplitudes', 'frequencies', 'phases'):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ParameterError(f'reference.{name} must be finite')

    def sample(self, t: float) -> ReferenceSample:
        """``x_d(t)``, ``x_d'(t)``, ``x_d''(t)`` (the kernel
        :func:`dz_control.kernels.reference.reference_sample`)."""
        return ReferenceSample(*reference_sample(reference_block(self), float(t)))


@dataclass(frozen=True)
class SetPoint:
    """A constant desired value."""

    offset: float = 0.0
    amplitudes: tuple[float, ...] = field(default=())

    def sample(self, t: float) -> ReferenceSample:
        """The set point, with zero derivatives (the kernel
        :func:`dz_control.kernels.reference.reference_sample`)."""
        return ReferenceSample(*reference_sample(reference_block(self), float(t)))


def reference_block(reference: MultiSine | SetPoint) -> NDArray[np.float64]:
    """The reference kernel's block ``[kind, offset, n, a.., w.., phi..]``."""
    if isinstance(reference, MultiSine):
        return np.array([MULTISINE, reference.offset, len(reference.amplitudes),
                         *reference.amplitudes, *reference.frequencies, *reference.phases],
                        dtype=float)
    return np.array([SETPOINT, reference.offset, 0.0])


def make_reference(kind: str, offset: float, amplitudes: list[float] | tuple[float, ...] = (),
                   frequencies: list[float] | tuple[float, ...] = (),
                   phases: list[float] | tuple[float, ...] = ()) -> MultiSine | SetPoint:
    """Build a reference from the ``reference.*`` parameters (``kind``: multisine | setpoint)."""
    if kind == 'multisine':
        return MultiSine(offset, tuple(amplitudes), tuple(frequencies), tuple(phases))
    if kind == 'setpoint':
        return SetPoint(offset)
    raise ParameterError(f'reference.kind must be multisine or setpoint; got {kind!r}')
