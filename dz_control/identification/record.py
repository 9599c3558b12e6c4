"""Recorded sweep samples and their reduction to one ``(V, mean T, n)`` point per step.

:func:`reduce_sweep` cuts the recorded samples into steps (runs of equal commands), drops the
settle part and averages the rest; :func:`run_sweep_offline` records a sweep from a
:class:`~dz_plant.simulator.PlantSimulator` without ROS, in the node's lockstep ordering.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dz_control.errors import IdentificationError
from dz_control.identification.schedule import SweepSchedule
from dz_plant.errors import ParameterError
from dz_plant.simulator import PlantSimulator

__all__ = ['ReducedSweep', 'SweepRecord', 'check_finite', 'reduce_sweep', 'run_sweep_offline']


@dataclass(frozen=True)
class SweepRecord:
    """Raw samples of a sweep, as the node (or a bag) sees them.

    Attributes:
        command_t: Stamp of each command (s), the stamp of the state it answers, shape
            ``(n_commands,)``.
        command_v: Commanded amplifier voltage (V), shape ``(n_commands,)``.
        state_t: Stamp of each joint state (s), shape ``(n_states,)``.
        torque: Torque sensor reading of each state (N m), shape ``(n_states,)``.
    """

    command_t: NDArray[np.float64]
    command_v: NDArray[np.float64]
    state_t: NDArray[np.float64]
    torque: NDArray[np.float64]


@dataclass(frozen=True)
class ReducedSweep:
    """One point per step of the staircase; every array has shape ``(n_steps,)``.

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


def check_finite(name: str, values: NDArray[np.float64], fix: str) -> None:
    """Raise unless every sample is finite (shared with the fit's input check).

    Args:
        name: What the samples are, for the message (e.g. ``'torque'``).
        values: The samples, any shape.
        fix: What the user should do about it, appended to the message.

    Raises:
        IdentificationError: counting the non-finite samples and naming the first.
    """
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

    Returns:
        One point per step that kept at least one sample, in time order.

    Raises:
        IdentificationError: on non-finite samples, no commands, or no sample left in any step.
        ParameterError: for a negative or non-finite ``settle_s``.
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
    check_finite('command voltage', cv, 'record only valid commands')
    check_finite('command stamp', ct, 'check the command header stamps')
    check_finite('torque', tq, 'check the torque sensor reading (joint_states effort)')
    check_finite('state stamp', st, 'check the joint_states header stamps')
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

    Returns:
        The record: one command and one state per sample, ``ceil(duration / dt) + 1`` of each.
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
