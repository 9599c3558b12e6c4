"""The sampled plant: model + dead-zone + DAC + sensors, advanced one sample at a time.

Timing convention (both clock modes of the node use it): at sample ``k`` (time ``t_k = k dt``) the
plant reports a :class:`Measurement` of ``x(t_k)``; the command ``v_k`` answering it is converted
by the DAC and held over ``[t_k, t_k + dt)``, during which the actuator produces
``DZ(v_k, t)``; :meth:`PlantSimulator.step` integrates to ``t_{k+1}``.

No ROS here: the node, the offline closed loop and the batch engine all drive this class.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dz_plant.deadzone import DeadZone
from dz_plant.errors import ParameterError, SimulationError
from dz_plant.models.base import PlantModel
from dz_plant.kernels import plant as _k
from dz_plant.kernels.integrator import history_capacity
from dz_plant.sensors import Dac, SensorConfig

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


#: Torque-sensor noise draws taken from the generator at a time (one realtime second at 2 kHz).
_NOISE_BLOCK = 2000


class PlantSimulator:
    """A plant model driven through a dead-zone by a DAC, observed through emulated sensors.

    Each sample is one call of the kernel :func:`dz_plant.kernels.plant.plant_step` on three
    arrays this object owns (constants, state, buffers); the offline loop and the batch engine
    call the same kernel on the same arrays (:meth:`kernel_arrays`).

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
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.sensors = sensors if sensors is not None else SensorConfig()
        self.dac = Dac(self.sensors)
        if initial_state is None or len(np.atleast_1d(initial_state)) == 0:
            x0 = np.asarray(model.default_initial_state(), dtype=float)
        else:
            x0 = np.asarray(initial_state, dtype=float)
        if x0.shape != (model.n_states,) or not np.all(np.isfinite(x0)):
            raise ParameterError(
                f'initial_state must be {model.n_states} finite numbers '
                f'({", ".join(model.state_names)}), got {x0.tolist()}')
        self._x0 = x0
        nx, nj = model.n_states, len(model.joint_names)
        quantum = [self.sensors.position_quantum(k) for k in model.joint_kinds]
        tau = model.delay_s
        cap = history_capacity(tau, self.dt / self.substeps) if tau > 0.0 else 1
        blocks = [deadzone.block(), self.dac.block, np.array(quantum, dtype=float),
                  np.array(model.position_index, dtype=float),
                  model.lock_mask().astype(float), x0, model.kernel_params()]
        header = np.zeros(_k.C_HEADER)
        header[[_k.C_MODEL, _k.C_NX, _k.C_NJ, _k.C_ACT, _k.C_DT, _k.C_SUBSTEPS, _k.C_HISTORY,
                _k.C_TAU, _k.C_CAP]] = (model.kernel_id, nx, nj, model.actuated_joint, self.dt,
                                        self.substeps, 1.0 if tau > 0.0 else 0.0, tau, cap)
        offset = _k.C_HEADER
        for slot, block in zip((_k.C_DZ, _k.C_DAC, _k.C_QUANTUM, _k.C_POSIDX, _k.C_LOCK,
                                _k.C_X0, _k.C_PARAMS), blocks):
            header[slot] = offset
            offset += block.size
        header[_k.C_NPARAMS] = blocks[-1].size
        #: Constants, state and buffers of the plant kernel (see :mod:`dz_plant.kernels.plant`).
        self.c = np.concatenate([header, *blocks])
        self.s = np.zeros(_k.S_HEADER + nx + 2 * nj)
        self.buf = np.zeros((2 * cap + 8, nx))
        self._deadzone = deadzone
        self._nx, self._nj = nx, nj
        self.reset()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Return to the initial state at ``t = 0``, re-seed the noise, clear the history."""
        locked = self.s[_k.S_LOCKED]
        _k.plant_reset(self.c, self.s, self.buf)
        self.s[_k.S_LOCKED] = locked
        self._rng = np.random.default_rng(self.sensors.seed)
        self._noise: list[float] = []  # draws taken from _rng not yet used (torque_noise)
        self._noise_at = 0

    @property
    def deadzone(self) -> DeadZone:
        """The true dead-zone; assigning one takes effect from the next sample."""
        return self._deadzone

    @deadzone.setter
    def deadzone(self, deadzone: DeadZone) -> None:
        o = int(self.c[_k.C_DZ])
        block = deadzone.block()
        self.c[o:o + block.size] = block
        self._deadzone = deadzone

    @property
    def locked(self) -> bool:
        """Whether the rotor is blocked (the states of :meth:`PlantModel.lock_mask` frozen)."""
        return bool(self.s[_k.S_LOCKED])

    @locked.setter
    def locked(self, value: bool) -> None:
        self.s[_k.S_LOCKED] = 1.0 if value else 0.0

    @property
    def step_index(self) -> int:
        """Index ``k`` of the current sample."""
        return int(self.s[_k.S_STEP])

    @property
    def x(self) -> NDArray[np.float64]:
        """The true state (a view: the kernel updates it in place)."""
        return self.s[_k.S_HEADER:_k.S_HEADER + self._nx]

    @property
    def t(self) -> float:
        """Current sample time (s), exact: ``step_index * dt``."""
        return self.step_index * self.dt

    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the true state (unmeasured entries included)."""
        return self.x.copy()

    def kernel_arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                     NDArray[np.float64]]:
        """``(c, s, buf)``: the arrays :func:`dz_plant.kernels.plant.plant_step` works on."""
        return self.c, self.s, self.buf

    # -- one sample --------------------------------------------------------------------------
    def torque_noise(self, samples: int | None = None) -> Any:
        """The next torque-sensor noise draw (N m or N), 0 without noise; with ``samples`` the
        next ``samples`` draws as an array (one ``normal`` call of ``n`` draws gives the same
        stream as ``n`` calls, so the compiled loop's noise is the sample-by-sample one).

        One draw at a time is served from a block of :data:`_NOISE_BLOCK` draws: a scalar
        ``normal`` call cost 2.7 us warm and about twice that on the realtime tick (measured
        2026-12-17), for the same stream."""
        noise = self.sensors.torque_noise_std
        if noise <= 0.0:
            return 0.0 if samples is None else np.zeros(samples)
        if samples is None:
            if self._noise_at == len(self._noise):
                self._noise = self._rng.normal(0.0, noise, _NOISE_BLOCK).tolist()
                self._noise_at = 0
            self._noise_at += 1
            return self._noise[self._noise_at - 1]
        held = np.array(self._noise[self._noise_at:self._noise_at + samples])
        self._noise_at += held.size
        return np.concatenate([held, self._rng.normal(0.0, noise, samples - held.size)])

    def readings(self) -> tuple[int, list[float], list[float], list[float]]:
        """``(k, positions, velocities, efforts)`` of the current sample as lists: what the
        node publishes (the torque sensor, noise included, on the actuated joint)."""
        s, o, nj = self.s.tolist(), _k.S_HEADER + self._nx, self._nj
        effort = [0.0] * nj
        effort[self.model.actuated_joint] = s[_k.S_EFFORT] + self.torque_noise()
        return int(s[_k.S_STEP]), s[o:o + nj], s[o + nj:o + 2 * nj], effort

    def measure(self) -> Measurement:
        """The sensors' reading at the current sample."""
        step, position, velocity, effort = self.readings()
        return Measurement(step=step, t=step * self.dt, position=np.array(position),
                           velocity=np.array(velocity), effort=np.array(effort),
                           voltage=float(self.s[_k.S_VOLTAGE]),
                           saturated=bool(self.s[_k.S_SATURATED]))

    def step(self, command_v: float, enabled: bool = True) -> None:
        """Apply ``command_v`` (V) through the DAC over one period and advance to the next sample.

        Args:
            command_v: Amplifier input voltage (V); must be finite (the node rejects others).
            enabled: ``False`` is torque-off: the amplifier output is 0 whatever the command.

        Raises:
            ValueError: for a non-finite command.
            SimulationError: when the delay history no longer holds a sample it needs (a substep
                shorter than the ring was sized for: a defect, not a user error).
        """
        command_v = float(command_v)
        if not math.isfinite(command_v):
            raise ValueError(f'command must be finite, got {command_v!r}')
        if _k.plant_step(self.c, self.s, self.buf, command_v, bool(enabled)):
            raise SimulationError('plant kernel: the delay history does not hold x(t - tau)')
