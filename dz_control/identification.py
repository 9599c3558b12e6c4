"""Dead-zone identification from a blocked-rotor torque sweep (paper 002 section 4.2, SPEC 2).

With the rotor blocked and the amplifier in current mode the torque sensor reads
``T = DZ(V) + noise``. The commissioning procedure has three pure steps, all here:

1. :func:`design_sweep`: a staircase of amplifier voltages, up and down (so a hysteresis or
   drift shows up as a misfit instead of biasing one breakpoint), repeated to average noise.
   Each step is held ``settle_s + hold_s``; the first ``settle_s`` are discarded.
2. :func:`reduce_sweep`: cuts the recorded samples into steps (runs of equal commands), drops
   the settle part and averages the rest, one ``(V, mean T, n)`` point per step.
3. :func:`fit_deadzone`: least squares of ``DZ(V; m_p, b_p, m_n, b_n)`` with the breakpoints
   estimated by the fit, robust to outliers, with 95 % confidence intervals.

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

No rclpy here: the node (:mod:`dz_control.ros.identify_node`), the offline bag path and the tests
all call these functions.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, stats

from dz_control.errors import IdentificationError
from dz_control.fileio import write_text_atomic
from dz_control.inverse import DeadZoneEstimate
from dz_plant.config import ParamSpec, resolve
from dz_plant.errors import ParameterError
from dz_plant.simulator import PlantSimulator

__all__ = ['DEFAULT_STEP_V', 'PARAMETER_NAMES', 'DeadZoneFit', 'IdentifyConfig', 'ReducedSweep',
           'SweepRecord', 'SweepSchedule', 'design_sweep', 'fit_deadzone', 'identify',
           'identify_config', 'identify_defaults', 'read_sweep_bag', 'reduce_sweep',
           'run_sweep_offline', 'write_parameter_file']

#: Order of the fitted parameters in arrays and covariances.
PARAMETER_NAMES = ('m_p', 'b_p', 'm_n', 'b_n')

# Guard against a user asking for millions of levels (typo in step_v); 10k steps is hours.
_MAX_LEVELS = 10_000
# Relative floor of the noise scale: noise-free data must not make the robust scale 0.
_SCALE_FLOOR = 1e-10
# More outliers than this means the model is wrong, not the points: refuse rather than trim.
_MAX_OUTLIER_FRACTION = 0.25
_MAX_TRIM_ITERATIONS = 20


# --------------------------------------------------------------------------------------------
# Sweep design
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepSchedule:
    """A voltage staircase: ``levels[i]`` (V) held for ``durations[i]`` (s), one after another.

    Attributes:
        levels: Step voltages (V), shape ``(n_steps,)``; consecutive levels differ.
        durations: Step durations (s), same shape; each is ``>= settle_s``.
        settle_s: Leading part of each step discarded by :func:`reduce_sweep` (s).
    """

    levels: NDArray[np.float64]
    durations: NDArray[np.float64]
    settle_s: float

    @property
    def starts(self) -> NDArray[np.float64]:
        """Start time of each step, relative to the sweep start (s)."""
        return np.concatenate(([0.0], np.cumsum(self.durations)[:-1]))

    @property
    def duration_s(self) -> float:
        """Total duration of the sweep (s)."""
        return float(np.sum(self.durations))

    def voltage_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Commanded voltage (V) at time ``t`` (s) since the sweep start; 0 V outside it.

        Vectorized over ``t``.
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


# --------------------------------------------------------------------------------------------
# Parameters of the identification node (``identify:`` section of the scenario files)
# --------------------------------------------------------------------------------------------
#: 32 LSB of the rig's PCI-1716 (16 bit over +-10 V, LSB = 20/65536 V): with this step every
#: level ``k * step_v`` is an exact DAC code (0 V is code 32768), so the fit sees the voltage
#: the amplifier really got, and 10/1024 is exact in binary floating point too.
DEFAULT_STEP_V = 10.0 / 1024.0


def identify_defaults() -> dict[str, ParamSpec]:
    """Every parameter of the identification node with its default, description and range."""
    return {
        'sweep.v_min': ParamSpec(-0.3, 'lowest sweep voltage (V), < 0; must pass b_n by '
                                 'min_branch_points levels', -10.0, 0.0),
        'sweep.v_max': ParamSpec(0.3, 'highest sweep voltage (V), > 0; must pass b_p by '
                                 'min_branch_points levels', 0.0, 10.0),
        'sweep.step_v': ParamSpec(DEFAULT_STEP_V, 'voltage increment; levels are k * step_v (V)',
                                  1e-6, 10.0),
        'sweep.settle_s': ParamSpec(0.02, 'discarded start of each step (s)', 0.0, 60.0),
        'sweep.hold_s': ParamSpec(0.05, 'averaged part of each step (s)', 1e-6, 60.0),
        'sweep.repeats': ParamSpec(2, 'up-down cycles, averaged', 1, 1000),
        'sweep.zero_s': ParamSpec(0.05, '0 V before and after the staircase (s)', 0.0, 60.0),
        'output': ParamSpec('', 'parameter file to write (controller: deadzone.*); '
                            "'' = only log the estimates"),
        'controller_node': ParamSpec('controller', 'section name written to the output file'),
        'joint': ParamSpec('', "actuated joint name; '' = the plant's only joint"),
        'lock_service': ParamSpec('plant/lock_rotor', 'std_srvs/SetBool service blocking the '
                                  'rotor (relative to the namespace)'),
        'service_timeout_s': ParamSpec(10.0, 'wait this long for the lock service (s)',
                                       0.0, 3600.0),
        'state_timeout_s': ParamSpec(5.0, 'fail when no joint state arrives for this long (s)',
                                     0.0, 3600.0),
        'confidence': ParamSpec(0.95, 'level of the reported confidence intervals', 0.5, 0.9999),
        'min_branch_points': ParamSpec(3, 'distinct levels needed on each active branch', 2, 1000),
        'outlier_threshold': ParamSpec(4.0, 'trim points beyond this many robust sigmas',
                                       1.0, 1e9),
    }


@dataclass(frozen=True)
class IdentifyConfig:
    """Validated settings of the identification node (see :func:`identify_defaults`)."""

    schedule: SweepSchedule
    output: str
    controller_node: str
    joint: str
    lock_service: str
    service_timeout_s: float
    state_timeout_s: float
    confidence: float
    min_branch_points: int
    outlier_threshold: float

    @property
    def fit_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`fit_deadzone`."""
        return {'confidence': self.confidence, 'min_branch_points': self.min_branch_points,
                'outlier_threshold': self.outlier_threshold}


def identify_config(values: Mapping[str, Any]) -> IdentifyConfig:
    """Validate flat identification parameters (defaults filled in) and design the sweep.

    Raises:
        ParameterError: naming the first invalid parameter.
    """
    r = resolve(values, identify_defaults())
    schedule = design_sweep(r['sweep.v_min'], r['sweep.v_max'], r['sweep.step_v'],
                            r['sweep.settle_s'], r['sweep.hold_s'], r['sweep.repeats'],
                            r['sweep.zero_s'])
    if not r['controller_node']:
        raise ParameterError('controller_node must not be empty')
    if not r['lock_service']:
        raise ParameterError('lock_service must not be empty')
    return IdentifyConfig(schedule=schedule, output=r['output'],
                          controller_node=r['controller_node'], joint=r['joint'],
                          lock_service=r['lock_service'],
                          service_timeout_s=r['service_timeout_s'],
                          state_timeout_s=r['state_timeout_s'], confidence=r['confidence'],
                          min_branch_points=r['min_branch_points'],
                          outlier_threshold=r['outlier_threshold'])


# --------------------------------------------------------------------------------------------
# Recording and reduction
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepRecord:
    """Raw samples of a sweep, as the node (or a bag) sees them.

    Attributes:
        command_t: Stamp of each command (s), the stamp of the state it answers.
        command_v: Commanded amplifier voltage (V).
        state_t: Stamp of each joint state (s).
        torque: Torque sensor reading of each state (N m).
    """

    command_t: NDArray[np.float64]
    command_v: NDArray[np.float64]
    state_t: NDArray[np.float64]
    torque: NDArray[np.float64]


@dataclass(frozen=True)
class ReducedSweep:
    """One point per step of the staircase.

    Attributes:
        voltage: Step voltage (V).
        torque: Mean torque over the held part of the step (N m).
        count: Number of samples averaged.
        std: Sample standard deviation within the step (N m; 0 for a single sample).
        t_start: Start of each step (s, stamp of its first command).
    """

    voltage: NDArray[np.float64]
    torque: NDArray[np.float64]
    count: NDArray[np.int64]
    std: NDArray[np.float64]
    t_start: NDArray[np.float64]


def _check_finite(name: str, values: NDArray[np.float64], fix: str) -> None:
    bad = ~np.isfinite(values)
    if np.any(bad):
        first = int(np.flatnonzero(bad)[0])
        raise IdentificationError(
            f'{int(bad.sum())} non-finite {name} sample(s) (first at index {first}, '
            f'value {values[first]!r}); {fix}')


def reduce_sweep(record: SweepRecord, settle_s: float) -> ReducedSweep:
    """Cut the samples into steps, drop each step's first ``settle_s``, average the rest.

    A step is a maximal run of equal consecutive commands, from the stamp of its first command
    ``t_a`` to that of the next step's first command ``t_b``. The states averaged for it are those
    stamped in ``(t_a + settle_s, t_b]``: the state at ``t_b`` still reports the torque of the
    command held over ``[t_b - dt, t_b)`` (SPEC timing, :mod:`dz_plant.simulator`), and a
    ``settle_s`` of a few samples covers the transport delay of a realtime loop. The schedule is
    not needed, so a bag of any staircase reduces the same way.

    Args:
        record: The raw samples; stamps in seconds, in any order.
        settle_s: Discarded start of each step (s), >= 0.

    Raises:
        IdentificationError: on non-finite samples, no commands, or no sample left in any step.
    """
    if not (math.isfinite(settle_s) and settle_s >= 0.0):
        raise ParameterError(f'sweep.settle_s must be >= 0, got {settle_s}')
    ct = np.asarray(record.command_t, dtype=float)
    cv = np.asarray(record.command_v, dtype=float)
    st = np.asarray(record.state_t, dtype=float)
    tq = np.asarray(record.torque, dtype=float)
    if ct.shape != cv.shape or st.shape != tq.shape or ct.ndim != 1 or st.ndim != 1:
        raise IdentificationError(
            'command stamps/voltages and state stamps/torques must be 1-D pairs of equal length')
    _check_finite('command voltage', cv, 'record only valid commands')
    _check_finite('command stamp', ct, 'check the command header stamps')
    _check_finite('torque', tq, 'check the torque sensor reading (joint_states effort)')
    _check_finite('state stamp', st, 'check the joint_states header stamps')
    if len(ct) == 0 or len(st) == 0:
        raise IdentificationError(
            f'no sweep data ({len(ct)} commands, {len(st)} joint states); check that the plant '
            'publishes joint_states and that the sweep ran')
    order = np.argsort(ct, kind='stable')
    ct, cv = ct[order], cv[order]
    order = np.argsort(st, kind='stable')
    st, tq = st[order], tq[order]
    new_step = np.concatenate(([True], np.diff(cv) != 0.0))
    t_start = ct[new_step]
    levels = cv[new_step]
    t_end = np.concatenate((t_start[1:], [np.inf]))
    # States in (t_a + settle_s, t_b]: the ranges of successive steps are disjoint even for
    # settle_s = 0 (the state at t_a still reports the previous command).
    lo = np.searchsorted(st, t_start + settle_s + 1e-9, side='right')
    hi = np.searchsorted(st, t_end + 1e-9, side='right')
    count = np.maximum(hi - lo, 0)
    keep = count > 0
    if not np.any(keep):
        raise IdentificationError(
            f'sweep.settle_s = {settle_s} s leaves no sample in any step; lower sweep.settle_s '
            'or raise sweep.hold_s')
    lo, count = lo[keep], count[keep]
    # Gather the samples of every kept step with one index array (no Python loop), then
    # two-pass mean and variance per step (no cancellation on large torques).
    seg = np.repeat(np.arange(len(lo)), count)
    offsets = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    vals = tq[np.repeat(lo, count) + offsets]
    mean = np.bincount(seg, weights=vals) / count
    var = np.bincount(seg, weights=(vals - mean[seg]) ** 2)
    std = np.sqrt(var / np.maximum(count - 1, 1))
    return ReducedSweep(voltage=levels[keep], torque=mean, count=count.astype(np.int64),
                        std=std, t_start=t_start[keep])


def run_sweep_offline(sim: PlantSimulator, schedule: SweepSchedule) -> SweepRecord:
    """Drive a :class:`PlantSimulator` through ``schedule`` with the rotor blocked.

    Same ordering as the node in lockstep: measure state ``k``, command the schedule's voltage
    at ``t_k`` (stamped ``t_k``), step. The simulator is locked for the sweep and restored to its
    previous lock state afterwards.

    Args:
        sim: The plant (its clock continues from wherever it is).
        schedule: The staircase; the sweep starts at the simulator's current sample.
    """
    n = int(math.ceil(schedule.duration_s / sim.dt - 1e-9)) + 1
    was_locked = sim.locked
    sim.locked = True
    t0 = sim.t
    joint = sim.model.actuated_joint
    ct = np.empty(n)
    cv = np.empty(n)
    tq = np.empty(n)
    try:
        for k in range(n):
            m = sim.measure()
            v = float(schedule.voltage_at(m.t - t0))
            ct[k] = m.t
            cv[k] = v
            tq[k] = m.effort[joint]
            sim.step(v)
    finally:
        sim.locked = was_locked
    return SweepRecord(command_t=ct, command_v=cv, state_t=ct.copy(), torque=tq)


# --------------------------------------------------------------------------------------------
# Fit
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DeadZoneFit:
    """Result of :func:`fit_deadzone`.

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


def _model(theta: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    m_p, b_p, m_n, b_n = theta
    return m_p * np.maximum(v - b_p, 0.0) + m_n * np.minimum(v - b_n, 0.0)


def _jacobian(theta: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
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
            (:attr:`ReducedSweep.count`); ``None`` = equal.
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
    _check_finite('voltage', v, 'drop or re-record them')
    _check_finite('torque', y, 'check the torque sensor reading (joint_states effort)')
    _check_finite('weight', w, 'weights must be finite')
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
    """:func:`reduce_sweep` then :func:`fit_deadzone` weighted by the samples per step."""
    reduced = reduce_sweep(record, settle_s)
    return fit_deadzone(reduced.voltage, reduced.torque, weights=reduced.count, **fit_options)


# --------------------------------------------------------------------------------------------
# Parameter file
# --------------------------------------------------------------------------------------------
def _yaml_float(x: float) -> str:
    """A float literal that both PyYAML (YAML 1.1) and the rcl parser read as a double."""
    s = repr(float(x))
    if 'e' in s and '.' not in s.split('e')[0]:
        # YAML 1.1 reads '1e-05' as a string; '1.0e-05' is a float everywhere.
        mantissa, exponent = s.split('e')
        s = f'{mantissa}.0e{exponent}'
    return s


def write_parameter_file(path: str | os.PathLike[str], fit: DeadZoneFit,
                         node_name: str = 'controller',
                         header: Sequence[str] = (),
                         extra: Mapping[str, float] | None = None) -> Path:
    """Write a ROS 2 parameter file setting the controller's dead-zone estimates, atomically.

    The file has one section ``<node_name>: ros__parameters:`` with ``deadzone.m_p``,
    ``deadzone.b_p``, ``deadzone.m_n``, ``deadzone.b_n`` (full float precision) and the
    intervals and fit quality as comments, so it can be passed to the controller with
    ``--ros-args --params-file PATH`` after the scenario file, or read by
    :func:`dz_control.scenario.load_scenario`. Written to a temporary file in the same directory
    and moved over ``path`` with :func:`os.replace`: a reader never sees a partial file, and a
    failure leaves any previous file untouched.

    Args:
        path: Destination file.
        fit: The fit to write.
        node_name: Section name (the controller node's name).
        header: Extra comment lines (e.g. the data source).
        extra: Further float parameters for the same section.

    Returns:
        The path written.
    """
    path = Path(path)
    lines = ['# Dead-zone estimates identified by dz-identify (dz_control.identification).']
    lines += [f'# {h}' for h in header]
    lines += [f'# {s}' for s in fit.summary_lines()]
    lines.append(f'# method: {fit.method}')
    lines += [f'{node_name}:', '  ros__parameters:']
    for name, value in zip(PARAMETER_NAMES, fit.values):
        lo, hi = fit.ci[name]
        lines.append(f'    deadzone.{name}: {_yaml_float(value)}'
                     f'  # {round(100 * fit.confidence)}% CI [{lo:.6g}, {hi:.6g}]')
    for name, value in (extra or {}).items():
        lines.append(f'    {name}: {_yaml_float(value)}')
    text = '\n'.join(lines) + '\n'
    directory = path.parent if str(path.parent) else Path('.')
    if not directory.is_dir():
        raise ParameterError(f'output directory {directory} does not exist')
    write_text_atomic(path, text, make_parents=False)
    return path


# --------------------------------------------------------------------------------------------
# Bags
# --------------------------------------------------------------------------------------------
def _stamp_s(msg: Any) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def read_sweep_bag(path: str | os.PathLike[str], joint: str = '',
                   state_topic: str = 'joint_states',
                   command_topic: str = 'drive/command') -> tuple[SweepRecord, str]:
    """Read a recorded sweep from a rosbag2 (or ROS 1) bag with rosbags' ``AnyReader``.

    Topics match by name suffix, so ``/joint_states`` and ``/ns/joint_states`` both count; the
    header stamps (sim time) are used, not the recording times.

    Args:
        path: Bag directory (rosbag2) or file.
        joint: Actuated joint name; ``''`` takes the command's single joint name.
        state_topic: Topic of the plant's ``sensor_msgs/JointState`` states.
        command_topic: Topic of the ``sensor_msgs/JointState`` voltage commands.

    Returns:
        The record and the joint name used.

    Raises:
        IdentificationError: if the bag cannot be read or lacks the topics or the joint.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    def matches(topic: str, name: str) -> bool:
        return topic == name or topic.endswith('/' + name.strip('/'))

    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as err:  # noqa: BLE001 - rosbags raises several unrelated types
        raise IdentificationError(f'could not open bag {path}: {err}') from None
    try:
        states = [c for c in reader.connections if matches(c.topic, state_topic)]
        commands = [c for c in reader.connections if matches(c.topic, command_topic)]
        for conns, topic in ((states, state_topic), (commands, command_topic)):
            if not conns:
                raise IdentificationError(
                    f'bag {path} has no {topic!r} topic (has: '
                    f'{", ".join(sorted({c.topic for c in reader.connections})) or "none"}); '
                    'record both joint_states and drive/command during the sweep')
        ct: list[float] = []
        cv: list[float] = []
        for conn, _, raw in reader.messages(connections=commands):
            msg = reader.deserialize(raw, conn.msgtype)
            names = list(msg.name)
            if not joint and len(names) == 1:
                joint = names[0]
            if joint in names and len(msg.effort) == len(names):
                ct.append(_stamp_s(msg))
                cv.append(float(msg.effort[names.index(joint)]))
        if not joint:
            raise IdentificationError(
                f'bag {path}: no single-joint command found; set the joint parameter')
        st: list[float] = []
        tq: list[float] = []
        for conn, _, raw in reader.messages(connections=states):
            msg = reader.deserialize(raw, conn.msgtype)
            names = list(msg.name)
            if joint in names and len(msg.effort) == len(names):
                st.append(_stamp_s(msg))
                tq.append(float(msg.effort[names.index(joint)]))
    finally:
        reader.close()
    if not ct or not st:
        raise IdentificationError(
            f'bag {path}: {len(ct)} commands and {len(st)} states for joint {joint!r}; check the '
            'joint name and that the bag holds a sweep')
    return SweepRecord(command_t=np.asarray(ct), command_v=np.asarray(cv),
                       state_t=np.asarray(st), torque=np.asarray(tq)), joint
