"""Run metrics on uniformly sampled signals (no ROS).

* :func:`rmse`: paper 000 eq. 27, ``sqrt(1/T integral(e^2) dt)``, by the rectangle rule on the
  sample grid (each sample holds for one period, as the zero-order-held command does).
* :func:`total_variation`: ``sum |v[k+1] - v[k]|`` (V for a voltage command).
* :func:`chattering_index`: sign changes per second of the increments ``v[k+1] - v[k]``; a
  smooth command changes direction a few times per reference period, a chattering one at up to
  half the sample rate. Zero increments (a DAC code held) do not count as a change.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ['chattering_index', 'max_abs', 'rmse', 'summarize', 'total_variation']


def rmse(e: ArrayLike) -> float:
    """Root mean square of the samples of ``e`` (eq. 27 on a uniform grid)."""
    e = np.asarray(e, dtype=float)
    return float(np.sqrt(np.mean(e * e))) if e.size else float('nan')


def max_abs(e: ArrayLike) -> float:
    """Largest ``|e|``."""
    e = np.asarray(e, dtype=float)
    return float(np.max(np.abs(e))) if e.size else float('nan')


def total_variation(v: ArrayLike) -> float:
    """``sum |v[k+1] - v[k]|``."""
    v = np.asarray(v, dtype=float)
    return float(np.sum(np.abs(np.diff(v)))) if v.size > 1 else 0.0


def chattering_index(v: ArrayLike, dt: float) -> float:
    """Sign changes per second of the increments of ``v`` sampled every ``dt`` (s)."""
    v = np.asarray(v, dtype=float)
    if v.size < 3:
        return 0.0
    s = np.sign(np.diff(v))
    s = s[s != 0.0]
    changes = np.count_nonzero(s[1:] != s[:-1]) if s.size > 1 else 0
    return float(changes / (dt * (v.size - 1)))


def summarize(error: ArrayLike, effort: ArrayLike, voltage: ArrayLike,
              dt: float) -> dict[str, float]:
    """The run summary figures: tracking and control RMSE, errors, command variation.

    Args:
        error: Tracking error of the regulated joint per sample (rad or m).
        effort: Desired effort before the inverse per sample (N m or N).
        voltage: Command after the inverse per sample (V).
        dt: Sample period (s).
    """
    error = np.asarray(error, dtype=float)
    return {
        'tracking_rmse': rmse(error),
        'max_error': max_abs(error),
        'final_error': float(abs(error[-1])) if error.size else float('nan'),
        'control_rmse': rmse(effort),
        'tv_command': total_variation(voltage),
        'chattering': chattering_index(voltage, dt),
    }
