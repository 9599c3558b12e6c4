"""The offline closed loop: a scenario's plant and control law, sample by sample, without ROS.

:func:`closed_loop` runs the very objects the nodes run (:class:`~dz_plant.simulator.PlantSimulator`
and :class:`~dz_control.config.ControlLaw`, both on the compiled kernels) in the nodes' order:
measure state ``k``, compute the command, hold it over ``[t_k, t_{k+1})``. It is the one sample
loop of the package: :func:`simulate` records a :class:`Trace` with it, and the batch engine
(:mod:`dz_control.batch`) calls it once per run.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dz_control.config import ControlLaw, build_control_law
from dz_control.kernels.loop import DIVERGED, PLANT_FAILED, columns
from dz_plant.config import build_plant
from dz_plant.errors import SimulationError
from dz_plant.simulator import PlantSimulator

__all__ = ['TRACE_KEYS', 'Trace', 'closed_loop', 'record_width', 'simulate',
           'trace_from_record']

#: The per-sample series of a :class:`Trace` besides the controller's signals.
TRACE_KEYS = ('t', 'position', 'velocity', 'true_state', 'reference', 'error', 'effort',
              'voltage', 'applied_voltage', 'torque')


@dataclass
class Trace:
    """Time series of an offline closed-loop run, one row per sample ``k``.

    Attributes:
        t: Sample times (s), shape ``(N,)``.
        position: Measured joint positions, ``(N, n_joints)``.
        velocity: Measured joint velocities, ``(N, n_joints)``.
        true_state: True plant state, ``(N, n_states)``.
        reference: ``x_d(t_k)``, ``(N,)``.
        error: Tracking error of the regulated joint, ``(N,)``.
        effort: Desired effort before the inverse, ``u`` (N m), ``(N,)``.
        voltage: Command after the inverse (V), ``(N,)``.
        applied_voltage: DAC output (V), ``(N,)``.
        torque: Actuator output ``DZ(V)`` reported by the torque sensor, ``(N,)``.
        signals: Controller internals, one array per name.
        diverged: True when the command stopped being finite; the trace ends there.
    """

    t: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    true_state: NDArray[np.float64]
    reference: NDArray[np.float64]
    error: NDArray[np.float64]
    effort: NDArray[np.float64]
    voltage: NDArray[np.float64]
    applied_voltage: NDArray[np.float64]
    torque: NDArray[np.float64]
    signals: dict[str, NDArray[np.float64]]
    diverged: bool = False


def closed_loop(sim: PlantSimulator, law: ControlLaw, samples: int) -> Trace:
    """Run ``samples`` samples of the closed loop from the simulator's current state.

    A compiled law (a built-in, or a plug-in with a kernel) runs in its compiled loop
    (``law.kernels.loop``, :func:`dz_control.kernels.loop.closed_loop` for the built-ins, one
    call for the whole run); a controller written in Python runs sample by sample here, on the
    same plant kernel.

    Args:
        sim: The plant (advanced in place).
        law: The control law (its adaptive state advances in place).
        samples: Number of samples ``N``.

    Returns:
        The trace; a run whose command stops being finite ends early with ``diverged`` set
        (the plant node would reject that command).

    Raises:
        SimulationError: when the plant kernel fails (the delay history was too short).
    """
    if law.compiled:
        return _compiled(sim, law, samples)
    cols: dict[str, list[Any]] = {k: [] for k in TRACE_KEYS}
    signals: dict[str, list[float]] = {}
    dt = sim.dt
    joint = sim.model.actuated_joint
    diverged = False
    for _ in range(samples):
        m = sim.measure()
        out = law.compute(m.t, m.position, m.velocity, dt)
        if not np.isfinite(out.voltage):
            diverged = True
            break
        cols['t'].append(m.t)
        cols['position'].append(m.position)
        cols['velocity'].append(m.velocity)
        cols['true_state'].append(sim.state)
        cols['reference'].append(out.reference.position)
        cols['error'].append(out.error)
        cols['effort'].append(out.effort)
        cols['voltage'].append(out.voltage)
        cols['applied_voltage'].append(m.voltage)
        cols['torque'].append(m.effort[joint])
        for key, value in out.signals.items():
            signals.setdefault(key, []).append(value)
        sim.step(out.voltage)
    nj, nx = len(sim.model.joint_names), sim.model.n_states
    shapes = {'position': (0, nj), 'velocity': (0, nj), 'true_state': (0, nx)}
    arrays = {k: np.asarray(v, dtype=float).reshape(shapes.get(k, (0,))) if not v
              else np.asarray(v, dtype=float) for k, v in cols.items()}
    return Trace(signals={k: np.asarray(v) for k, v in signals.items()}, diverged=diverged,
                 **arrays)


def _compiled(sim: PlantSimulator, law: ControlLaw, samples: int) -> Trace:
    rec = np.empty((samples, record_width(sim, law)))
    c, s, buf = sim.kernel_arrays()
    done, status = law.kernels.loop(c, s, buf, law.cc, law.cs, law.out,
                                    sim.torque_noise(samples), rec)
    return trace_from_record(sim, law, rec, done, status)


def record_width(sim: PlantSimulator, law: ControlLaw) -> int:
    """Columns of a full record row of the compiled loop for this plant and law."""
    cols = columns(len(sim.model.joint_names), sim.model.n_states, len(law.signals_names))
    return cols['signals'].stop


def trace_from_record(sim: PlantSimulator, law: ControlLaw, rec: NDArray[np.float64],
                      done: int, status: int) -> Trace:
    """The :class:`Trace` of a compiled run's full record (``done`` rows, the loop's status).

    Raises:
        SimulationError: when the plant kernel failed (the delay history was too short).
    """
    if status == PLANT_FAILED:
        raise SimulationError('plant kernel: the delay history does not hold x(t - tau)')
    cols = columns(len(sim.model.joint_names), sim.model.n_states, len(law.signals_names))
    # Views of the record's columns, not copies: the twenty column copies cost ~2.4 ms of a
    # 10 s run's ~20 ms (median real-time factor 378 -> 432 in the same process, 12 runs
    # each, interleaved). The trace owns the record through them.
    rec = rec[:done]
    return Trace(t=np.arange(done) * sim.dt, position=rec[:, cols['position']],
                 velocity=rec[:, cols['velocity']], true_state=rec[:, cols['true_state']],
                 reference=rec[:, 5], error=rec[:, 0], effort=rec[:, 1], voltage=rec[:, 2],
                 applied_voltage=rec[:, 3], torque=rec[:, 4],
                 signals={n: rec[:, cols['signals'].start + i]
                          for i, n in enumerate(law.signals_names)},
                 diverged=status == DIVERGED)


def simulate(plant_params: Mapping[str, Any], controller_params: Mapping[str, Any],
             duration_s: float) -> Trace:
    """Run the sampled closed loop of a scenario offline for ``duration_s`` of sim time.

    Args:
        plant_params: Flat plant parameters (``plant`` section of a scenario).
        controller_params: Flat controller parameters (``controller`` section).
        duration_s: Sim time (s); ``round(duration_s * rate_hz)`` samples are produced.

    Raises:
        ParameterError: naming the first invalid parameter.
    """
    cfg, sim = build_plant(plant_params)
    law, _ = build_control_law(controller_params)
    return closed_loop(sim, law, int(round(duration_s * cfg.rate_hz)))
