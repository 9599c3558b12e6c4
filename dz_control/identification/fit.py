"""The dead-zone fit: robust piecewise-linear least squares with confidence intervals.

:func:`fit_deadzone` fits ``DZ(V; m_p, b_p, m_n, b_n)`` to ``(V, T)`` points, with the
breakpoints estimated by the fit, robust to outliers, with 95 % confidence intervals;
:func:`identify` reduces a recorded sweep and fits it.

Fit method (the decisions the paper leaves open):

* Start: for each side, the exact global least-squares hinge by profiling over the breakpoint
  (between two consecutive levels the active set is fixed and the fit is a linear regression in
  closed form), vectorized; so noise-free data are recovered exactly.
* Robust refinement: :func:`scipy.optimize.least_squares` on all four parameters with the
  ``soft_l1`` loss, scale = 1.4826 MAD of the start residuals.
* Outliers: iterative trimming: points with ``|r| > outlier_threshold * sigma`` (``sigma`` the
  MAD scale of the current residuals; default 4, which a Gaussian point passes with probability
  0.99994, so a 250-point sweep loses a good point only 1.5 % of the time) are dropped and the
  fit is redone by ordinary (weighted) least squares, until the inlier set stops changing; more
  than 25 % outliers is an error, not a fit.
* Intervals: asymptotic covariance of that final least-squares fit,
  ``cov = s^2 (J^T W J)^-1`` with ``s^2`` the weighted residual variance on ``n - 4`` degrees of
  freedom, Student-t quantiles. For a continuous hinge this is the standard large-sample result
  (Feder 1975); the unit tests check the coverage over 100 seeded trials. Intervals are marginal;
  :meth:`DeadZoneFit.interval` also gives Bonferroni-simultaneous ones (all four at once).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, stats

from dz_control.errors import IdentificationError
from dz_control.identification.record import SweepRecord, check_finite, reduce_sweep
from dz_control.identification.result import PARAMETER_NAMES, DeadZoneFit
from dz_plant.errors import ParameterError

__all__ = ['fit_deadzone', 'identify']

# Relative floor of the noise scale: noise-free data must not make the robust scale 0.
_SCALE_FLOOR = 1e-10
# More outliers than this means the model is wrong, not the points: refuse rather than trim.
_MAX_OUTLIER_FRACTION = 0.25
_MAX_TRIM_ITERATIONS = 20


def _model(theta: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``DZ(v; theta)`` (N m) for ``theta = (m_p, b_p, m_n, b_n)``, ``v`` (V) of shape ``(n,)``."""
    m_p, b_p, m_n, b_n = theta
    return m_p * np.maximum(v - b_p, 0.0) + m_n * np.minimum(v - b_n, 0.0)


def _jacobian(theta: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``d DZ(v; theta) / d theta``, shape ``(n, 4)`` in :data:`PARAMETER_NAMES` order."""
    m_p, b_p, m_n, b_n = theta
    right = v > b_p
    left = v < b_n
    jac = np.zeros((len(v), 4))
    jac[:, 0] = np.where(right, v - b_p, 0.0)
    jac[:, 1] = np.where(right, -m_p, 0.0)
    jac[:, 2] = np.where(left, v - b_n, 0.0)
    jac[:, 3] = np.where(left, -m_n, 0.0)
    return jac


def _mad_scale(r: NDArray[np.float64]) -> float:
    """Robust standard deviation of ``r``: 1.4826 times its median absolute deviation."""
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def _profile_hinge(x: NDArray[np.float64], y: NDArray[np.float64],
                   w: NDArray[np.float64]) -> tuple[float, float]:
    """Global least-squares ``(m, b)`` of ``y = m (x - b)_+`` with ``0 <= b``, exactly.

    ``x > 0`` are the points of one side (the caller mirrors the left side). Profile over the
    breakpoint: with ``b`` between consecutive levels ``x_j <= b < x_{j+1}`` the active set is
    fixed, the model is the line ``a x + c`` on it (``b = -c/a``) and 0 elsewhere, so each
    interval's optimum is a weighted linear regression (suffix sums, O(n)) when its ``b`` falls
    inside the interval, or else lies on the interval's end, where ``m`` is closed-form. The best
    candidate over all intervals is the global optimum, so noise-free data are fitted exactly.
    """
    order = np.argsort(x)
    x, y, w = x[order], y[order], w[order]
    n = x.size
    total = float(np.sum(w * y * y))
    # Candidates with b at a level (or 0): m = sum(w h y) / sum(w h^2), h = (x - b)_+.
    ends = np.unique(np.concatenate(([0.0], x)))
    h = np.maximum(x[None, :] - ends[:, None], 0.0)
    shh = (w * h * h).sum(axis=1)
    shy = (w * h * y).sum(axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        m_end = np.where(shh > 0.0, shy / shh, 0.0)
        sse_end = total - np.where(shh > 0.0, shy * shy / shh, 0.0)
    sse_end = np.where(m_end > 0.0, sse_end, np.inf)   # a falling branch is not a dead-zone
    best = (float(sse_end.min()), float(m_end[np.argmin(sse_end)]),
            float(ends[np.argmin(sse_end)]))
    # Interior candidates: active set {i >= j} (levels sorted), line fit by suffix sums.
    sw = np.cumsum((w)[::-1])[::-1]
    sx = np.cumsum((w * x)[::-1])[::-1]
    sy = np.cumsum((w * y)[::-1])[::-1]
    sxx = np.cumsum((w * x * x)[::-1])[::-1]
    sxy = np.cumsum((w * x * y)[::-1])[::-1]
    syy = np.cumsum((w * y * y)[::-1])[::-1]
    with np.errstate(divide='ignore', invalid='ignore'):
        det = sw * sxx - sx * sx
        a = (sw * sxy - sx * sy) / det
        c = (sy - a * sx) / sw
        b = -c / a
        sse_line = syy - a * sxy - c * sy
        sse = (total - syy) + sse_line
    lower_end = np.concatenate(([0.0], x[:-1]))        # b must exceed the last inactive level
    ok = (det > 1e-300 * np.maximum(sw * sxx, 1e-300)) & (a > 0.0) & (b >= lower_end) \
        & (b <= x) & np.isfinite(sse)
    # Several equal levels share one interval: only the first index of a level starts one.
    ok &= np.concatenate(([True], x[1:] != x[:-1])) if n else ok
    if np.any(ok):
        i = int(np.argmin(np.where(ok, sse, np.inf)))
        if sse[i] < best[0]:
            best = (float(sse[i]), float(a[i]), float(b[i]))
    return best[1], best[2]


def _active_levels(v: NDArray[np.float64], y: NDArray[np.float64],
                   threshold: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distinct voltages whose torque is clearly positive (right) / negative (left)."""
    right = np.unique(v[(v > 0.0) & (y > threshold)])
    left = np.unique(v[(v < 0.0) & (y < -threshold)])
    return right, left


def _level_medians(v: NDArray[np.float64],
                   y: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distinct voltages (sorted, shape ``(n_levels,)``) and the median torque at each."""
    levels, inverse = np.unique(v, return_inverse=True)
    med = np.array([np.median(y[inverse == i]) for i in range(len(levels))])
    return levels, med


def _check_monotonic(v: NDArray[np.float64], y: NDArray[np.float64], span: float) -> float:
    """Raise unless the torque rises with the voltage; return the level noise scale (N m).

    Works on the per-level medians (robust to one bad repeat of a level) smoothed by a 5-point
    running median (robust to two adjacent bad levels), so isolated outliers, which the fit
    trims, do not count as non-monotonic. The tolerance is 5 sqrt(2) times the noise of a level,
    estimated from the MAD of second differences (zero on the linear branches and in the band).
    """
    levels, med = _level_medians(v, y)
    # 5-point running median (3 at the ends): two adjacent bad levels, e.g. the first steps of
    # a realtime sweep answered late, are outliers for the fit to trim, not non-monotonic.
    smooth = med.copy()
    for half in (1, 2):
        if len(levels) >= 2 * half + 1:
            window = np.stack([med[i:len(med) - 2 * half + i] for i in range(2 * half + 1)])
            smooth[half:len(med) - half] = np.median(window, axis=0)
    sigma = _mad_scale(np.diff(med, 2)) / math.sqrt(6.0) if len(levels) >= 5 else 0.0
    tol = 5.0 * math.sqrt(2.0) * sigma + 1e-9 * span
    drops = np.diff(smooth)
    i = int(np.argmin(drops)) if len(drops) else 0
    if len(drops) and drops[i] < -tol:
        raise IdentificationError(
            f'torque is not monotonic in the voltage: it falls by {-drops[i]:.4g} N m between '
            f'{levels[i]:.6g} V and {levels[i + 1]:.6g} V (noise tolerance {tol:.3g} N m); check '
            'the torque sensor sign and wiring, that the rotor is blocked (lock_rotor), and that '
            'the sweep stays in the amplifier\'s linear range (lower sweep.v_max / raise '
            'sweep.v_min)')
    return sigma


def fit_deadzone(voltage: ArrayLike, torque: ArrayLike, weights: ArrayLike | None = None,
                 confidence: float = 0.95, min_branch_points: int = 3,
                 outlier_threshold: float = 4.0) -> DeadZoneFit:
    """Fit ``DZ(V; m_p, b_p, m_n, b_n)`` to ``(V, T)`` points (see the module docstring).

    Args:
        voltage: Amplifier voltages (V), shape ``(n,)``.
        torque: Measured torques (N m), shape ``(n,)``.
        weights: Relative inverse variances, e.g. the number of samples averaged per point
            (:attr:`~dz_control.identification.record.ReducedSweep.count`); ``None`` = equal.
        confidence: Level of the reported intervals, in (0, 1).
        min_branch_points: Distinct voltage levels required on each active branch, >= 2.
        outlier_threshold: Trim points beyond this many robust standard deviations, > 0;
            ``inf`` disables trimming.

    Returns:
        The estimates, intervals and goodness of fit.

    Raises:
        IdentificationError: when the data cannot support a fit (the message says what to
            change): non-finite samples, no crossing of a breakpoint, too few points on a
            branch, torque not monotonic.
        ParameterError: for invalid ``confidence``, ``min_branch_points``, ``outlier_threshold``.
    """
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f'confidence must be in (0, 1), got {confidence}')
    if isinstance(min_branch_points, bool) or int(min_branch_points) != min_branch_points \
            or min_branch_points < 2:
        raise ParameterError(f'min_branch_points must be an integer >= 2, got {min_branch_points}')
    if not outlier_threshold > 0.0:
        raise ParameterError(f'outlier_threshold must be > 0, got {outlier_threshold}')
    v = np.asarray(voltage, dtype=float).ravel()
    y = np.asarray(torque, dtype=float).ravel()
    w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=float).ravel()
    if not (v.shape == y.shape == w.shape):
        raise IdentificationError(
            f'voltage, torque and weights must have equal lengths, got {v.size}, {y.size}, '
            f'{w.size}')
    check_finite('voltage', v, 'drop or re-record them')
    check_finite('torque', y, 'check the torque sensor reading (joint_states effort)')
    check_finite('weight', w, 'weights must be finite')
    if np.any(w <= 0.0):
        raise IdentificationError('weights must be > 0 (e.g. the sample count of each step)')
    w = w / w.mean()
    if v.size == 0:
        raise IdentificationError('no data points; run the sweep first')
    if not (v.min() < 0.0 < v.max()):
        raise IdentificationError(
            f'the sweep covers [{v.min():.6g}, {v.max():.6g}] V: it must include negative and '
            'positive voltages to cross both breakpoints; set sweep.v_min < 0 < sweep.v_max')
    span = float(np.max(np.abs(y))) if y.size else 0.0
    level_sigma = _check_monotonic(v, y, span)

    # Which levels are on an active branch, before fitting: the band must be crossed on both
    # sides, with enough distinct levels to estimate a slope and a breakpoint with dof to spare.
    threshold = 5.0 * level_sigma + 1e-9 * span + 1e-300
    right, left = _active_levels(v, y, threshold)
    band = v[np.abs(y) <= threshold]
    for side, active, param, other in (('positive', right, 'b_p', 'sweep.v_max'),
                                       ('negative', left, 'b_n', 'sweep.v_min')):
        if len(active) == 0:
            reach = np.max(np.abs(v[v > 0] if side == 'positive' else v[v < 0]))
            raise IdentificationError(
                f'the sweep does not cross the {side} breakpoint {param}: no voltage gives a '
                f'torque clearly beyond the noise ({threshold:.3g} N m) on that side; extend '
                f'{other} (|V| up to {reach:.6g} V was swept)')
        if len(active) < min_branch_points:
            raise IdentificationError(
                f'too few points on the {side} branch: {len(active)} distinct voltage level(s) '
                f'beyond {param}, need {min_branch_points}; extend {other} or lower sweep.step_v')
    if band.size == 0 or not np.any((band > left.max() if left.size else True)
                                    & (band < right.min() if right.size else True)):
        raise IdentificationError(
            'no voltage level inside the dead band (torque ~ 0): the breakpoints would be '
            'extrapolated; include 0 V in the sweep (levels are multiples of sweep.step_v)')

    # 1. Start: profile each side's hinge separately (the two sides share no parameter).
    pos = v > 0.0
    neg = v < 0.0
    m_p0, b_p0 = _profile_hinge(v[pos], y[pos], w[pos])
    m_n0, b_n0 = _profile_hinge(-v[neg], -y[neg], w[neg])
    theta = np.array([m_p0, b_p0, m_n0, -b_n0])
    sw = np.sqrt(w)
    floor = _SCALE_FLOOR * max(span, 1e-300)

    def residuals(th: NDArray[np.float64], mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        return sw[mask] * (_model(th, v[mask]) - y[mask])

    def jac(th: NDArray[np.float64], mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        return sw[mask, None] * _jacobian(th, v[mask])

    all_points = np.ones(v.size, dtype=bool)
    # Bounds keep each breakpoint on its own side of 0 and the slopes positive.
    lower = np.array([0.0, 0.0, 0.0, -np.inf])
    upper = np.array([np.inf, np.inf, np.inf, 0.0])
    theta = np.clip(theta, lower + 1e-12, np.minimum(upper, np.inf) - 1e-12)
    # 2. Robust refinement (soft-L1), scale from the start residuals.
    scale = max(_mad_scale(residuals(theta, all_points)), floor)
    sol = optimize.least_squares(residuals, theta, jac=jac, args=(all_points,), loss='soft_l1',
                                 f_scale=scale, bounds=(lower, upper), method='trf',
                                 x_scale='jac', xtol=1e-12, ftol=1e-12, gtol=1e-12)
    theta = sol.x
    # 3. Iterative trimming + ordinary least squares on the inliers.
    inliers = all_points
    for _ in range(_MAX_TRIM_ITERATIONS):
        r_all = residuals(theta, all_points)
        scale = max(_mad_scale(r_all[inliers]), floor)
        new = np.abs(r_all) <= outlier_threshold * scale
        if new.sum() < (1.0 - _MAX_OUTLIER_FRACTION) * v.size:
            raise IdentificationError(
                f'{v.size - int(new.sum())} of {v.size} points are outliers (more than '
                f'{100 * _MAX_OUTLIER_FRACTION:.0f} %): the data do not follow a dead-zone; check '
                'the torque sensor, that the rotor is blocked, and raise sweep.hold_s to average '
                'more samples per step')
        sol = optimize.least_squares(residuals, theta, jac=jac, args=(new,), bounds=(lower, upper),
                                     method='trf', x_scale='jac', xtol=1e-14, ftol=1e-14,
                                     gtol=1e-14)
        theta = sol.x
        if np.array_equal(new, inliers):
            break
        inliers = new
    m_p, b_p, m_n, b_n = (float(x) for x in theta)

    vi, yi, wi = v[inliers], y[inliers], w[inliers]
    n_right = int(np.unique(vi[vi > b_p]).size)
    n_left = int(np.unique(vi[vi < b_n]).size)
    for side, count, param, other in (('positive', n_right, 'b_p', 'sweep.v_max'),
                                      ('negative', n_left, 'b_n', 'sweep.v_min')):
        if count < min_branch_points:
            raise IdentificationError(
                f'too few points on the {side} branch after the fit: {count} distinct voltage '
                f'level(s) beyond {param} = {b_p if param == "b_p" else b_n:.6g} V, need '
                f'{min_branch_points}; extend {other} or lower sweep.step_v')
    dof = int(inliers.sum()) - 4
    if dof < 1:
        raise IdentificationError(
            f'{int(inliers.sum())} points for 4 parameters leaves no degree of freedom for the '
            'intervals; lower sweep.step_v or raise sweep.repeats')

    # 4. Asymptotic covariance of the final least-squares fit.
    r = residuals(theta, inliers)
    jw = jac(theta, inliers)
    s2 = float(r @ r) / dof
    jtj = jw.T @ jw
    try:
        cov = s2 * np.linalg.inv(jtj)
    except np.linalg.LinAlgError:
        raise IdentificationError(
            'the fit is degenerate (singular Jacobian): the levels do not determine all four '
            'parameters; lower sweep.step_v or extend the range') from None
    stderr = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    tq = float(stats.t.ppf(0.5 + confidence / 2.0, dof))
    ci = {name: (float(val - tq * se), float(val + tq * se))
          for name, val, se in zip(PARAMETER_NAMES, theta, stderr)}
    raw = _model(theta, vi) - yi
    ybar = float(np.sum(wi * yi) / np.sum(wi))
    sst = float(np.sum(wi * (yi - ybar) ** 2))
    r2 = 1.0 - float(r @ r) / sst if sst > 0.0 else float('nan')
    # Weights were normalized to mean 1 over all points; one raw sample has weight 1/mean(count)
    # relative to that, so the per-sample noise is s * sqrt(mean count) when weights are counts.
    mean_w = 1.0 if weights is None else float(np.mean(np.asarray(weights, dtype=float)))
    return DeadZoneFit(
        m_p=m_p, b_p=b_p, m_n=m_n, b_n=b_n,
        stderr=(float(stderr[0]), float(stderr[1]), float(stderr[2]), float(stderr[3])),
        covariance=cov, confidence=float(confidence), ci=ci, dof=dof, r_squared=r2,
        residual_rms=float(np.sqrt(np.mean(raw * raw))),
        noise_std=math.sqrt(s2 * mean_w), n_points=int(v.size),
        n_outliers=int(v.size - inliers.sum()), inliers=inliers.copy(),
        branch_points=(n_right, n_left),
        method=('piecewise-linear LSQ: breakpoint profile start, soft-L1 refinement, '
                f'{outlier_threshold:g}-sigma (MAD) iterative trimming, OLS on inliers; '
                f'{round(100 * confidence)}% CI from the asymptotic covariance, Student-t '
                f'({dof} dof)'))


def identify(record: SweepRecord, settle_s: float, **fit_options: Any) -> DeadZoneFit:
    """:func:`~dz_control.identification.record.reduce_sweep` then :func:`fit_deadzone`
    weighted by the samples per step.

    Args:
        record: The raw samples of a sweep.
        settle_s: Discarded start of each step (s), >= 0 (``sweep.settle_s``).
        **fit_options: Keyword arguments of :func:`fit_deadzone` (e.g.
            :attr:`~dz_control.identification.config.IdentifyConfig.fit_options`).

    Returns:
        The fit of the reduced points.

    Raises:
        IdentificationError: when the data cannot support a fit.
        ParameterError: for an invalid ``settle_s`` or fit option.
    """
    reduced = reduce_sweep(record, settle_s)
    return fit_deadzone(reduced.voltage, reduced.torque, weights=reduced.count, **fit_options)

