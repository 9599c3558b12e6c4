"""The result of a dead-zone fit: estimates, covariance, intervals, fit quality.

:class:`DeadZoneFit` is what :func:`~dz_control.identification.fit.fit_deadzone` returns and
:func:`~dz_control.identification.paramfile.write_parameter_file` writes; it turns into the
controller's :class:`~dz_control.inverse.DeadZoneEstimate`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from dz_control.inverse import DeadZoneEstimate

__all__ = ['PARAMETER_NAMES', 'DeadZoneFit']

#: Order of the fitted parameters in arrays and covariances.
PARAMETER_NAMES = ('m_p', 'b_p', 'm_n', 'b_n')


@dataclass(frozen=True)
class DeadZoneFit:
    """Result of :func:`~dz_control.identification.fit.fit_deadzone`.

    Attributes:
        m_p: Right slope (N m/V).
        b_p: Right breakpoint (V).
        m_n: Left slope (N m/V).
        b_n: Left breakpoint (V).
        stderr: Standard errors in :data:`PARAMETER_NAMES` order (units as the estimates).
        covariance: Asymptotic covariance, ``(4, 4)``, same order.
        confidence: Level of :attr:`ci` (e.g. 0.95).
        ci: Marginal confidence interval ``(low, high)`` of each parameter, by name.
        dof: Residual degrees of freedom, ``n_points - n_outliers - 4``.
        r_squared: Weighted coefficient of determination on the inliers.
        residual_rms: RMS of the inlier residuals (N m), unweighted.
        noise_std: Estimated std of one raw sample (N m): ``s`` scaled by the unit weight.
        n_points: Points given to the fit.
        n_outliers: Points trimmed as outliers.
        inliers: Boolean mask of the points kept, shape ``(n_points,)``.
        branch_points: Distinct voltage levels on the ``(right, left)`` active branches.
        method: One-line description of the estimator and the interval method.
    """

    m_p: float
    b_p: float
    m_n: float
    b_n: float
    stderr: tuple[float, float, float, float]
    covariance: NDArray[np.float64]
    confidence: float
    ci: dict[str, tuple[float, float]]
    dof: int
    r_squared: float
    residual_rms: float
    noise_std: float
    n_points: int
    n_outliers: int
    inliers: NDArray[np.bool_] = field(repr=False)
    branch_points: tuple[int, int]
    method: str

    @property
    def values(self) -> tuple[float, float, float, float]:
        """``(m_p, b_p, m_n, b_n)``."""
        return (self.m_p, self.b_p, self.m_n, self.b_n)

    def interval(self, name: str, level: float | None = None,
                 simultaneous: bool = False) -> tuple[float, float]:
        """Confidence interval of one parameter.

        Args:
            name: One of :data:`PARAMETER_NAMES`.
            level: Confidence level; ``None`` uses :attr:`confidence`.
            simultaneous: Bonferroni-adjust so that all four intervals hold jointly with
                probability at least ``level``.
        """
        if name not in PARAMETER_NAMES:
            raise ValueError(f'unknown parameter {name!r}; expected one of {PARAMETER_NAMES}')
        level = self.confidence if level is None else float(level)
        if not 0.0 < level < 1.0:
            raise ValueError(f'level must be in (0, 1), got {level}')
        alpha = (1.0 - level) / (len(PARAMETER_NAMES) if simultaneous else 1)
        half = float(stats.t.ppf(1.0 - alpha / 2.0, self.dof)) * self.stderr[
            PARAMETER_NAMES.index(name)]
        value = self.values[PARAMETER_NAMES.index(name)]
        return (value - half, value + half)

    def contains(self, m_p: float, b_p: float, m_n: float, b_n: float,
                 simultaneous: bool = False) -> tuple[bool, bool, bool, bool]:
        """Whether each given value lies inside its interval at :attr:`confidence`."""
        out = []
        for name, value in zip(PARAMETER_NAMES, (m_p, b_p, m_n, b_n)):
            lo, hi = self.interval(name, simultaneous=simultaneous)
            out.append(bool(lo <= value <= hi))
        return (out[0], out[1], out[2], out[3])

    def estimate(self) -> DeadZoneEstimate:
        """The estimates as the controller's :class:`~dz_control.inverse.DeadZoneEstimate`."""
        return DeadZoneEstimate(m_p=self.m_p, b_p=self.b_p, m_n=self.m_n, b_n=self.b_n)

    def summary_lines(self) -> list[str]:
        """Human-readable lines: each estimate with its interval, then the fit quality."""
        units = {'m_p': 'N m/V', 'b_p': 'V', 'm_n': 'N m/V', 'b_n': 'V'}
        pct = round(100 * self.confidence)
        lines = []
        for name, value in zip(PARAMETER_NAMES, self.values):
            lo, hi = self.ci[name]
            lines.append(f'{name} = {value:.6g} {units[name]}  ({pct}% CI [{lo:.6g}, {hi:.6g}])')
        lines.append(
            f'R^2 = {self.r_squared:.6f}, residual RMS = {self.residual_rms:.3g} N m, '
            f'noise std = {self.noise_std:.3g} N m, {self.n_points} points, '
            f'{self.n_outliers} outliers trimmed, branch levels (p, n) = {self.branch_points}')
        return lines
