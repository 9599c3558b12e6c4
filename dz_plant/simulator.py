"""The sampled plant: model + dead-zone + DAC + sensors, advanced one sample at a time.

Timing convention (both clock modes of the node use it): at sample ``k`` (time ``t_k = k dt``) the
plant reports a :class:`Measurement` of ``x(t_k)``; the command ``v_k`` answering it is converted
by the DAC and held over ``[t_k, t_k + dt)``, during which the actuator produces
``DZ(v_k, t)``; :meth:`PlantSimulator.step` integrates to ``t_{k+1}``.

No ROS here: the node, the offline closed loop and the batch engine all drive this class.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_plant.deadzone import DeadZone
from dz_plant.errors import ParameterError
from dz_plant.integrator import DelayBuffer, rk4_step
from dz_plant.models.base import PlantModel
from dz_plant.sensors import Dac, SensorConfig, quantize

__all__ = ['Measurement', 'PlantSimulator']


@dataclass(frozen=True)
class Measurement:
    """What the emulated sensors report at one sample.

    Attributes:
        step: Sample index ``k``.
        t: Sample time ``k dt`` (s).
        position: Quantized joint positions (rad or m), shape ``(n_joints,)``.
        velocity: Backward-differenced quantized positions (rad/s or m/s).
        effort: Torque sensor reading on the actuated joint (N m or N), 0 on the others.
        voltage: DAC output applied over the previous period (V).
        saturated: Whether the previous command saturated the DAC.
    """

    step: int
    t: float
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]
    voltage: float
    saturated: bool


class PlantSimulator:
    """A plant model driven through a dead-zone by a DAC, observed through emulated sensors.

    Args:
        model: The plant dynamics.
        deadzone: The actuator dead-zone (the truth, not the controller's estimate).
        dt: Sample period (s).
        substeps: RK4 steps per sample.
        sensors: DAC, encoder and torque sensor settings.
        initial_state: Initial state; ``None`` uses the model's default.
    """

    def __init__(self, model: PlantModel, deadzone: DeadZone, dt: float = 5e-4,
                 substeps: int = 1, sensors: SensorConfig | None = None,
                 initial_state: ArrayLike | None = None) -> None:
        if not (np.isfinite(dt) and dt > 0.0):
            raise ParameterError(f'sample period must be > 0, got {dt}')
        if substeps < 1:
            raise ParameterError(f'substeps must be >= 1, got {substeps}')
        self.model = model
        self.deadzone = deadzone
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.sensors = sensors if sensors is not None else SensorConfig()
        self.dac = Dac(self.sensors)
        self._quantum = np.array([self.sensors.position_quantum(k) for k in model.joint_kinds])
        if initial_state is None or len(np.atleast_1d(initial_state)) == 0:
            self._x0 = np.asarray(model.default_initial_state(), dtype=float)
        else:
            self._x0 = np.asarray(initial_state, dtype=float)
        if self._x0.shape != (model.n_states,) or not np.all(np.isfinite(self._x0)):
            raise ParameterError(
                f'initial_state must be {model.n_states} finite numbers '
                f'({", ".join(model.state_names)}), got {self._x0.tolist()}')
        self._lock_mask = model.lock_mask()
        self.locked = False
        self.reset()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Return to the initial state at ``t = 0``, re-seed the noise, clear the history."""
        self.step_index = 0
        self.x = self._x0.copy()
        self._rng = np.random.default_rng(self.sensors.seed)
        self._voltage = 0.0
        self._saturated = False
        self._effort = 0.0
        self._prev_position = quantize(self.model.joint_positions(self.x), self._quantum)
        self._velocity = np.zeros_like(self._prev_position)
        self._history: DelayBuffer | None = None
        if self.model.delay_s > 0.0:
            h = self.dt / self.substeps
            self._history = DelayBuffer(self.model.delay_s, h, self.x)
            self._history.push(self.x, self._rhs_delayed(0.0, self.x, 0.0))

    @property
    def t(self) -> float:
        """Current sample time (s), exact: ``step_index * dt``."""
        return self.step_index * self.dt

    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the true state (unmeasured entries included)."""
        return self.x.copy()

    # -- one sample --------------------------------------------------------------------------
    def measure(self) -> Measurement:
        """The sensors' reading at the current sample."""
        effort = np.zeros(len(self.model.joint_names))
        noise = self.sensors.torque_noise_std
        effort[self.model.actuated_joint] = self._effort + (
            self._rng.normal(0.0, noise) if noise > 0.0 else 0.0)
        return Measurement(step=self.step_index, t=self.t,
                           position=self._prev_position.copy(), velocity=self._velocity.copy(),
                           effort=effort, voltage=self._voltage, saturated=self._saturated)

    def step(self, command_v: float, enabled: bool = True) -> None:
        """Apply ``command_v`` (V) through the DAC over one period and advance to the next sample.

        Args:
            command_v: Amplifier input voltage (V); must be finite (the node rejects others).
            enabled: ``False`` is torque-off: the amplifier output is 0 whatever the command.
        """
        if not np.isfinite(command_v):
            raise ValueError(f'command must be finite, got {command_v!r}')
        v_out, saturated = self.dac.convert(command_v)
        self._voltage = float(v_out) if enabled else 0.0
        self._saturated = bool(saturated) and enabled
        t0 = self.t
        h = self.dt / self.substeps
        x = self.x
        for i in range(self.substeps):
            t = t0 + i * h
            x_new = self._integrate(t, x, h, enabled)
            if self.locked:
                x_new = np.where(self._lock_mask, x, x_new)
            x = x_new
            if self._history is not None:
                self._history.push(x, self._rhs_delayed(t + h, x, self._torque(t + h, enabled)))
        self.x = x
        self.step_index += 1
        self._effort = float(self._torque(self.t, enabled))
        position = quantize(self.model.joint_positions(self.x), self._quantum)
        self._velocity = (position - self._prev_position) / self.dt
        self._prev_position = position

    # -- internals ---------------------------------------------------------------------------
    def _torque(self, t: float, enabled: bool) -> float:
        return float(self.deadzone(self._voltage, t)) if enabled else 0.0

    def _rhs_delayed(self, t: float, x: NDArray[np.float64], u: float) -> NDArray[np.float64]:
        assert self._history is not None
        return self.model.dynamics(t, x, u, self._history.read(t))

    def _integrate(self, t: float, x: NDArray[np.float64], h: float,
                   enabled: bool) -> NDArray[np.float64]:
        model = self.model
        if self._history is not None:
            history = self._history

            def f(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                return model.dynamics(s, y, self._torque(s, enabled), history.read(s))
        elif self.deadzone.time_varying:
            def f(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                return model.dynamics(s, y, self._torque(s, enabled))
        else:
            u = self._torque(t, enabled)  # the held command gives a constant torque

            def f(s: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                return model.dynamics(s, y, u)
        return rk4_step(f, t, x, h)
