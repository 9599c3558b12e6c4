"""Run-figure kernels: the summary of one run's sampled error, effort and voltage.

The definitions of :mod:`dz_control.metrics` (eq. 27 RMSE on the sample grid, max and final
``|e|``, total variation, chattering index), as kernels so that the batch engine computes each
run's figures on the core that ran it (:func:`dz_control.kernels.loop.closed_loops`): computed
after the runs in Python they were a serial 2.9 ms per 10 s run, a third of a 2-thread batch's
wall time (measured: 200 runs, 2.54 s on one thread, 1.56 s on two). Sums are sequential.
"""
from __future__ import annotations

import math

import numpy as np

from dz_plant.kernels.jit import kernel

__all__ = ['SUMMARY', 'chattering_index', 'max_abs', 'rmse', 'summarize', 'total_variation']

#: The figures :func:`summarize` writes, in order.
SUMMARY = ('tracking_rmse', 'max_error', 'final_error', 'control_rmse', 'tv_command',
           'chattering')


@kernel
def rmse(e: np.ndarray) -> float:
    """Root mean square of the samples (eq. 27 on a uniform grid); NaN when empty."""
    n = e.shape[0]
    if n == 0:
        return math.nan
    total = 0.0
    for i in range(n):
        total += e[i] * e[i]
    return math.sqrt(total / n)


@kernel
def max_abs(e: np.ndarray) -> float:
    """Largest ``|e|`` (NaN when empty or when a sample is NaN)."""
    if e.shape[0] == 0:
        return math.nan
    m = abs(e[0])
    for i in range(1, e.shape[0]):
        a = abs(e[i])
        if a > m or a != a:
            m = a
    return m


@kernel
def total_variation(v: np.ndarray) -> float:
    """``sum |v[k+1] - v[k]|``; 0 for fewer than two samples."""
    total = 0.0
    for i in range(1, v.shape[0]):
        total += abs(v[i] - v[i - 1])
    return total


@kernel
def chattering_index(v: np.ndarray, dt: float) -> float:
    """Sign changes per second of the increments of ``v`` (every ``dt`` s); a zero increment (a
    DAC code held) is no change; 0 for fewer than three samples."""
    n = v.shape[0]
    if n < 3:
        return 0.0
    changes = 0
    last = 0.0
    for i in range(1, n):
        d = v[i] - v[i - 1]
        s = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
        if s != 0.0:
            if last != 0.0 and s != last:
                changes += 1
            last = s
    return changes / (dt * (n - 1))


@kernel
def summarize(error: np.ndarray, effort: np.ndarray, voltage: np.ndarray, dt: float,
              out: np.ndarray) -> None:
    """``out`` = the :data:`SUMMARY` figures of one run (units of error, effort, V, 1/s)."""
    out[0] = rmse(error)
    out[1] = max_abs(error)
    out[2] = abs(error[error.shape[0] - 1]) if error.shape[0] else math.nan
    out[3] = rmse(effort)
    out[4] = total_variation(voltage)
    out[5] = chattering_index(voltage, dt)
