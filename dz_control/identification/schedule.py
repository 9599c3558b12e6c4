"""The blocked-rotor sweep: a staircase of amplifier voltages (:func:`design_sweep`).

A staircase up and down (so a hysteresis or drift shows up as a misfit instead of biasing one
breakpoint), repeated to average noise. Each step is held ``settle_s + hold_s``; the first
``settle_s`` are discarded by :func:`~dz_control.identification.record.reduce_sweep`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_plant.errors import ParameterError

__all__ = ['SweepSchedule', 'design_sweep']

# Guard against a user asking for millions of levels (typo in step_v); 10k steps is hours.
_MAX_LEVELS = 10_000


@dataclass(frozen=True)
class SweepSchedule:
    """A voltage staircase: ``levels[i]`` (V) held for ``durations[i]`` (s), one after another.

    Attributes:
        levels: Step voltages (V), shape ``(n_steps,)``; consecutive levels differ.
        durations: Step durations (s), same shape; each is ``>= settle_s``.
        settle_s: Leading part of each step discarded by
            :func:`~dz_control.identification.record.reduce_sweep` (s).
    """

    levels: NDArray[np.float64]
    durations: NDArray[np.float64]
    settle_s: float

    @property
    def starts(self) -> NDArray[np.float64]:
        """Start time of each step, relative to the sweep start (s), shape ``(n_steps,)``."""
        return np.concatenate(([0.0], np.cumsum(self.durations)[:-1]))

    @property
    def duration_s(self) -> float:
        """Total duration of the sweep (s)."""
        return float(np.sum(self.durations))

    def voltage_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Commanded voltage (V) at time ``t`` (s) since the sweep start; 0 V outside it.

        Vectorized over ``t``: the result has the shape of ``t``.
        """
        t = np.asarray(t, dtype=float)
        # Sample times are k*dt in floating point: a step boundary that falls on a sample must
        # switch at that sample, not one later, so compare with a 1 ns tolerance.
        idx = np.searchsorted(self.starts, t + 1e-9, side='right') - 1
        inside = (t >= -1e-9) & (t < self.duration_s - 1e-9)
        return np.where(inside, self.levels[np.clip(idx, 0, len(self.levels) - 1)], 0.0)


def design_sweep(v_min: float, v_max: float, step_v: float, settle_s: float, hold_s: float,
                 repeats: int = 1, zero_s: float = 0.0) -> SweepSchedule:
    """Design the staircase: multiples of ``step_v`` in ``[v_min, v_max]``, up then down.

    The levels are ``k * step_v`` (so 0 V, inside every dead band, is always one of them, and a
    ``step_v`` that is a multiple of the DAC LSB makes every level an exact DAC code). One
    repeat is ``v_min -> v_max -> v_min``; consecutive equal levels (the turning points) merge
    into one step held twice as long. ``zero_s`` of 0 V precede and follow the staircase, so the
    amplifier starts and ends at rest (the rotor is released only after that).

    Args:
        v_min: Lowest voltage (V), < 0.
        v_max: Highest voltage (V), > 0.
        step_v: Voltage increment (V), > 0.
        settle_s: Discarded start of each step (s), >= 0.
        hold_s: Averaged part of each step (s), > 0.
        repeats: Number of up-down cycles, >= 1.
        zero_s: 0 V before and after the staircase (s), >= 0.

    Raises:
        ParameterError: naming the ``sweep.*`` parameter that is out of range.
    """
    for name, value in (('v_min', v_min), ('v_max', v_max), ('step_v', step_v),
                        ('settle_s', settle_s), ('hold_s', hold_s), ('zero_s', zero_s)):
        if not math.isfinite(value):
            raise ParameterError(f'sweep.{name} must be finite, got {value!r}')
    if not v_min < 0.0:
        raise ParameterError(
            f'sweep.v_min must be < 0 to cross the negative breakpoint, got {v_min}')
    if not v_max > 0.0:
        raise ParameterError(
            f'sweep.v_max must be > 0 to cross the positive breakpoint, got {v_max}')
    if not step_v > 0.0:
        raise ParameterError(f'sweep.step_v must be > 0, got {step_v}')
    if settle_s < 0.0:
        raise ParameterError(f'sweep.settle_s must be >= 0, got {settle_s}')
    if not hold_s > 0.0:
        raise ParameterError(f'sweep.hold_s must be > 0, got {hold_s}')
    if isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1:
        raise ParameterError(f'sweep.repeats must be an integer >= 1, got {repeats}')
    if zero_s < 0.0:
        raise ParameterError(f'sweep.zero_s must be >= 0, got {zero_s}')
    k_lo = math.ceil(v_min / step_v - 1e-9)
    k_hi = math.floor(v_max / step_v + 1e-9)
    if k_hi - k_lo + 1 > _MAX_LEVELS:
        raise ParameterError(
            f'sweep.step_v = {step_v} gives {k_hi - k_lo + 1} levels in [{v_min}, {v_max}] '
            f'(max {_MAX_LEVELS}); raise sweep.step_v')
    if k_lo >= 0 or k_hi <= 0:
        raise ParameterError(
            f'sweep.step_v = {step_v} is larger than the range [{v_min}, {v_max}] on one side; '
            'lower sweep.step_v')
    up = np.arange(k_lo, k_hi + 1, dtype=float) * step_v
    cycle = np.concatenate((up, up[::-1]))
    seq = np.tile(cycle, int(repeats))
    keep = np.concatenate(([True], np.diff(seq) != 0.0))
    # Merge each run of equal levels into one step, durations adding up.
    run_id = np.cumsum(keep) - 1
    levels = seq[keep]
    durations = np.bincount(run_id, minlength=len(levels)) * (settle_s + hold_s)
    if zero_s > 0.0:
        levels = np.concatenate(([0.0], levels, [0.0]))
        durations = np.concatenate(([zero_s], durations, [zero_s]))
    return SweepSchedule(levels=levels, durations=durations.astype(float),
                         settle_s=float(settle_s))
