"""Run metrics on uniformly sampled signals (no ROS).

* :func:`rmse`: paper 000 eq. 27, ``sqrt(1/T integral(e^2) dt)``, by the rectangle rule on the
  sample grid (each sample holds for one period, as the zero-order-held command does).
* :func:`total_variation`: ``sum |v[k+1] - v[k]|`` (V for a voltage command).
* :func:`chattering_index`: sign changes per second of the increments ``v[k+1] - v[k]``; a
  smooth command changes direction a few times per reference period, a chattering one at up to
  half the sample rate. Zero increments (a DAC code held) do not count as a change.
* :func:`jumps_per_s`, :func:`hf_rms`, :func:`sign_changes_per_s`: how often a command jumps by
  more than :data:`JUMP_V`, the RMS left after a :data:`HF_WINDOW_S` moving average, and how
  often a demand crosses zero (the supplementary chattering figures of ``dz-run reproduce``).

Every figure of the package is computed here: the run summaries of ``dz-run``, the batch engine
and sweeps (:func:`summarize`), the bag analysis and the reproduction report.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from dz_control.kernels import metrics as _k

__all__ = ['HF_WINDOW_S', 'JUMP_V', 'chattering_index', 'held_rmse', 'hf_rms', 'jumps_per_s',
           'max_abs', 'rmse', 'sign_changes_per_s', 'summarize', 'total_variation']

#: Command jumps: |dV| above this (V) per sample. A third of the non-smooth inverse's jump
#: across the band, b_p - b_n = 0.145 V on the PMSM, and ~60x the few-mV steps that encoder
#: quantization causes through k_z = 1000 (which dominate the chattering index).
JUMP_V = 0.05
#: Window of the moving average whose residual is the high-frequency RMS (s): 10 ms passes the
#: reference (<= 0.6 Hz) and the closed-loop transients and keeps sample-to-sample jitter.
HF_WINDOW_S = 0.01


def _series(x: ArrayLike) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=float).ravel()


def rmse(e: ArrayLike) -> float:
    """Root mean square of the samples of ``e`` (eq. 27 on a uniform grid; the kernel
    :func:`dz_control.kernels.metrics.rmse`)."""
    return float(_k.rmse(_series(e)))


def max_abs(e: ArrayLike) -> float:
    """Largest ``|e|``."""
    return float(_k.max_abs(_series(e)))


def total_variation(v: ArrayLike) -> float:
    """``sum |v[k+1] - v[k]|``."""
    return float(_k.total_variation(_series(v)))


def chattering_index(v: ArrayLike, dt: float) -> float:
    """Sign changes per second of the increments of ``v`` sampled every ``dt`` (s)."""
    return float(_k.chattering_index(_series(v), float(dt)))


def jumps_per_s(v: ArrayLike, dt: float, threshold: float = JUMP_V) -> float:
    """Samples with ``|v[k+1] - v[k]| > threshold`` per second.

    Args:
        v: Samples, shape ``(n,)`` (V for a voltage command).
        dt: Sample period (s).
        threshold: Smallest jump counted, in the unit of ``v`` (V by default).

    Returns:
        Jumps per second (1/s); 0 for fewer than two samples.
    """
    v = np.asarray(v, dtype=float)
    return float(np.count_nonzero(np.abs(np.diff(v)) > threshold) / (dt * (v.size - 1))) \
        if v.size > 1 else 0.0


def hf_rms(x: ArrayLike, dt: float, window_s: float = HF_WINDOW_S) -> float:
    """RMS of ``x`` minus its centred moving average over ``window_s`` (edges dropped).

    Args:
        x: Samples, shape ``(n,)`` (any unit; V for a command, rad for an error).
        dt: Sample period (s).
        window_s: Length of the moving average (s); at least two samples.

    Returns:
        The high-frequency RMS, in the unit of ``x``; NaN when ``x`` has no more than two
        windows of samples.
    """
    x = np.asarray(x, dtype=float)
    w = max(2, int(round(window_s / dt)))
    if x.size <= 2 * w:
        return float('nan')
    smooth = np.convolve(x, np.ones(w) / w, mode='same')
    return rmse((x - smooth)[w:-w])


def sign_changes_per_s(u: ArrayLike, dt: float) -> float:
    """Sign changes of ``u`` per second, exact zeros skipped.

    Args:
        u: Samples, shape ``(n,)`` (N m or N for an effort demand).
        dt: Sample period (s).

    Returns:
        Sign changes per second over the ``n - 1`` sample periods (1/s); 0 when fewer than two
        samples are non-zero.
    """
    s = np.sign(np.asarray(u, dtype=float))
    s = s[s != 0.0]
    return float(np.count_nonzero(s[1:] != s[:-1]) / (dt * (len(u) - 1))) if s.size > 1 else 0.0


def summarize(error: ArrayLike, effort: ArrayLike, voltage: ArrayLike,
              dt: float) -> dict[str, float]:
    """The run summary figures: tracking and control RMSE, errors, command variation (the
    kernel :func:`dz_control.kernels.metrics.summarize`, which the batch engine runs per run).

    Args:
        error: Tracking error of the regulated joint per sample (rad or m).
        effort: Desired effort before the inverse per sample (N m or N).
        voltage: Command after the inverse per sample (V).
        dt: Sample period (s).
    """
    out = np.empty(len(_k.SUMMARY))
    _k.summarize(_series(error), _series(effort), _series(voltage), float(dt), out)
    return dict(zip(_k.SUMMARY, out.tolist()))


def held_rmse(stamps: ArrayLike, e: ArrayLike, period_ns: int) -> float:
    """Eq. 27 on irregular stamps: each sample held until the next one (the last for one
    period); non-finite samples are left out. On a uniform grid it is :func:`rmse`.

    Args:
        stamps: Sample stamps (ns), shape ``(N,)``, increasing.
        e: Samples, shape ``(N,)``.
        period_ns: Nominal sample period (ns), the hold of the last sample.
    """
    stamps = np.asarray(stamps, dtype=np.int64)
    e = np.asarray(e, dtype=float)
    ok = np.isfinite(e)
    stamps, e = stamps[ok], e[ok]
    if e.size == 0 or period_ns <= 0:
        return rmse(e)
    hold = np.append(np.diff(stamps), period_ns).astype(float)
    hold = np.where(hold > 0, hold, 0.0)
    total = float(hold.sum())
    if total <= 0:
        return rmse(e)
    return float(np.sqrt(np.sum(e * e * hold) / total))
