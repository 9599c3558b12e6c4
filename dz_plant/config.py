"""Plant parameters: the flat ``name -> value`` schema the node declares, and the builder.

The plant node's ROS parameters and ``config/<scenario>.yaml`` use these flat names:

* ``model``, ``rate_hz``, ``clock_mode``, ``substeps``, ``command_timeout_s``,
  ``lockstep_timeout_s``, ``initial_state``;
* ``deadzone.m_p``, ``deadzone.b_p``, ``deadzone.m_n``, ``deadzone.b_n`` and the time variation
  ``deadzone.m_p_amp``, ``deadzone.b_p_amp``, ``deadzone.m_n_amp``, ``deadzone.b_n_amp``,
  ``deadzone.omega``, ``deadzone.phase``;
* ``physics.<field>`` for every field of the model's parameter dataclass;
* ``sensors.<field>`` for every field of :class:`~dz_plant.sensors.SensorConfig`.

:func:`plant_defaults` lists them with their defaults (so the node declares exactly what the
core knows), :func:`build_plant` turns a mapping of them into a :class:`PlantSimulator`, raising
:class:`ParameterError` naming the offending parameter.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from dz_plant.deadzone import DeadZone
from dz_plant.errors import ParameterError
from dz_plant.models import MODEL_NAMES, PlantModel, model_class
from dz_plant.sensors import SensorConfig
from dz_plant.simulator import PlantSimulator

__all__ = ['CLOCK_MODES', 'PlantConfig', 'ParamSpec', 'build_plant', 'plant_defaults',
           'plant_config']

CLOCK_MODES = ('realtime', 'lockstep')

# The paper 002 dead-zone is the default everywhere a scenario does not set its own.
_DEADZONE_DEFAULTS: dict[str, float] = {
    'm_p': 36.65, 'b_p': 0.082, 'm_n': 38.54, 'b_n': -0.063,
    'm_p_amp': 0.0, 'b_p_amp': 0.0, 'm_n_amp': 0.0, 'b_n_amp': 0.0, 'omega': 1.0, 'phase': 0.0,
}
_SLOPE = '[N m/V; N/V for the cart, 1/V for the delay examples]'
_DEADZONE_DOCS: dict[str, str] = {
    'm_p': f'true right slope m_p of the actuator dead-zone, DZ(v) = m_p (v - b_p) for v >= b_p, '
           f'> 0 {_SLOPE}',
    'b_p': 'true right breakpoint b_p of the actuator dead-zone (> 0 for a static band) [V]',
    'm_n': f'true left slope m_n of the actuator dead-zone, DZ(v) = m_n (v - b_n) for v <= b_n, '
           f'> 0 {_SLOPE}',
    'b_n': 'true left breakpoint b_n of the actuator dead-zone (< 0 for a static band) [V]',
    'm_p_amp': f'amplitude of the time variation m_p(t) = m_p + m_p_amp sin(omega t + phase), '
               f'0 = static {_SLOPE}',
    'b_p_amp': 'amplitude of the time variation b_p(t) = b_p + b_p_amp sin(omega t + phase), '
               '0 = static [V]',
    'm_n_amp': f'amplitude of the time variation m_n(t) = m_n + m_n_amp sin(omega t + phase), '
               f'0 = static {_SLOPE}',
    'b_n_amp': 'amplitude of the time variation b_n(t) = b_n + b_n_amp sin(omega t + phase), '
               '0 = static [V]',
    'omega': 'angular frequency omega of the dead-zone time variation (> 0 when it varies) '
             '[rad/s]',
    'phase': 'phase of the dead-zone time variation sin(omega t + phase) [rad]',
}
#: The plant parameters a running node takes (the dead-zone truth, deadzone.*, and these);
#: every other one is read once, at start (read_only).
_LIVE = frozenset({'command_timeout_s'})


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: default, description, numeric range (``None`` = open) and
    whether it can change while the node runs.

    The description says what the value is in words and ends with its unit in square brackets
    (SI, as the value is given: ``[Hz]``, ``[N m/V]``, ``[us]``); ``[unitless]`` for a pure
    number, count, index, flag or name. ``read_only`` parameters are read once, at start.
    """

    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    read_only: bool = False


def _top_level_specs() -> dict[str, ParamSpec]:
    return {
        'model': ParamSpec('pmsm', 'plant model, selects the physics.* schema: '
                           f'{", ".join(MODEL_NAMES)}, an installed plug-in (dz_servo.models) '
                           'or package.module:Class [unitless]'),
        'rate_hz': ParamSpec(2000.0, 'sample rate fs [Hz]', 1.0, 20000.0),
        'clock_mode': ParamSpec('realtime', 'realtime (wall-clock deadlines) or lockstep '
                                '(step k+1 waits for the command answering state k) [unitless]'),
        'substeps': ParamSpec(1, 'RK4 steps per sample [unitless]', 1, 1000),
        'command_timeout_s': ParamSpec(
            0.05, 'realtime: torque-off after this long without a valid command [s]', 0.0, 60.0),
        'lockstep_timeout_s': ParamSpec(
            5.0, 'lockstep: error out when no command answers a state for this long [s]',
            0.0, 3600.0),
        'joint_prefix': ParamSpec('', 'prefix for the published joint names [unitless]'),
        'duration_s': ParamSpec(0.0, 'stop after this much sim time; 0 = run until shut down [s]',
                                0.0, 1e9),
        'wait_for_commander': ParamSpec(
            False, 'realtime: tick only once a drive/command publisher and min_subscribers '
            'joint_states subscribers are connected; false (the default, as a drive does) '
            'streams joint_states from the start, torque off until a fresh command (lockstep '
            'always waits) [unitless]'),
        'wait_for_reset': ParamSpec(
            False, 'realtime: count duration_s from the first ~/reset (dz-run resets the plant '
            'once the loop and the recorder are connected, so the run starts at sample 0) '
            '[unitless]'),
        'max_command_age': ParamSpec(
            4, 'realtime: a command is applied only if it answers one of the last '
            'max_command_age samples (1 = only the answer to the previous state); any other '
            'command is counted stale and does not feed the watchdog [samples]', 1, 1000),
        'record_ring': ParamSpec(
            '', 'realtime: the shared-memory ring (dz_plant/record_ring.py) each published '
            "state is also written to, for dz-run's recorder; '' = none (dz-run sets it) "
            '[unitless]'),
        'loop_link': ParamSpec(
            '', 'realtime: the two inherited pipe ends "READ_FD,WRITE_FD" of the private link to the controller (dz_plant/loop_link.py): states go out and commands come in over it, and no DDS command is read; '' = DDS (dz-run sets it) [unitless]'),
        'realtime_priority': ParamSpec(
            80, 'realtime executable: SCHED_FIFO priority of the tick thread, below the DDS '
            'threads (dds_priority) and the controller (0 = normal scheduling for every '
            'thread; needs root or CAP_SYS_NICE), see dz_plant/rt.py [unitless]', 0, 99),
        'dds_priority': ParamSpec(
            84, 'realtime executable: SCHED_FIFO priority of every other thread of the process '
            '(DDS receive threads, executor), above the tick thread [unitless]', 0, 99),
        'cpu': ParamSpec(
            -1, 'realtime executable: the CPU every thread is pinned to, the same as the '
            "controller's (-1 = the last CPU, -2 = no pinning) [unitless]", -2, 4095),
        'spin_margin_us': ParamSpec(
            20.0, 'realtime: sleep until this long before each deadline, then spin to it. '
            'Under SCHED_FIFO (no timer slack) with the CPU kept awake a bare sleep overshot by '
            'p50/p99 26/64 us, measured; every us of margin costs that much CPU per tick, and '
            'plant + controller must stay well below the 95% at which the kernel throttles FIFO. '
            '20, not 50: a 2 kHz FIFO loop alone (session 9 host) spent 13 us of CPU a tick '
            'with 20 (lateness p50/p99 1/3-13 us) and 43-49 with 50, and the plant tick thread '
            'fell from 41 to 35-38% of the shared CPU [us]',
            0.0, 10000.0),
        'keep_awake': ParamSpec(
            True, 'realtime executable: hold /dev/cpu_dma_latency at 0 us while running, so '
            'the CPU polls instead of idling between ticks (see dz_plant/rt.py) [unitless]'),
        'commander': ParamSpec(
            '', 'the node whose drive/command publishers may own the drive (relative to the '
            "plant's namespace, e.g. controller, or absolute); '' = the first publisher whose "
            'valid command is applied (dz-run names its controller); see '
            'dz_plant/ros/commander.py [unitless]'),
        'min_subscribers': ParamSpec(
            1, 'start only once joint_states has this many subscribers (e.g. controller + '
            'recorder = 2, so a bag holds state 0) [unitless]', 1, 64),
    }


def plant_defaults(model: str = 'pmsm') -> dict[str, ParamSpec]:
    """Every plant parameter for ``model`` with its default and description.

    Raises:
        ParameterError: if ``model`` is not a registered model.
    """
    return _specs(model, model_class(model))


def _specs(model: str, cls: type[PlantModel]) -> dict[str, ParamSpec]:
    # Built once per model (the table is constant; ParamSpec is frozen): rebuilding it for
    # each run of a 1,000-run batch cost ~0.5 s of its ~5 s (profiled).
    return dict(_spec_table(model, cls))


@functools.lru_cache(maxsize=None)
def _spec_table(model: str, cls: type[PlantModel]) -> dict[str, ParamSpec]:
    specs = _top_level_specs()
    specs['model'] = dataclasses.replace(specs['model'], default=model)
    for name, value in _DEADZONE_DEFAULTS.items():
        specs[f'deadzone.{name}'] = ParamSpec(value, _DEADZONE_DOCS[name])
    specs['initial_state'] = ParamSpec(
        [float(v) for v in cls(None).default_initial_state()],
        f'initial state ({", ".join(cls.state_names)}) [SI: rad, m, rad/s, m/s; unitless for '
        'the delay examples]')
    for f in dataclasses.fields(cls.params_type):
        specs[f'physics.{f.name}'] = ParamSpec(
            f.default, f.metadata.get('doc', f.name), f.metadata.get('min'), f.metadata.get('max'))
    for f in dataclasses.fields(SensorConfig):
        specs[f'sensors.{f.name}'] = ParamSpec(f.default, f.metadata.get('doc', f.name))
    return {name: dataclasses.replace(spec, read_only=name not in _LIVE and
                                      not name.startswith('deadzone.'))
            for name, spec in specs.items()}


@dataclass(frozen=True)
class PlantConfig:
    """A plant section resolved once: the node-level settings, the model class and the flat
    resolved values (defaults filled in) the simulator is built from."""

    model: str
    rate_hz: float
    clock_mode: str
    command_timeout_s: float
    lockstep_timeout_s: float
    joint_prefix: str
    duration_s: float
    wait_for_commander: bool
    min_subscribers: int
    realtime_priority: int
    model_cls: type[PlantModel]
    values: dict[str, Any]


def _typed(name: str, value: Any, default: Any) -> Any:
    """Coerce ``value`` to the type of ``default`` or raise naming the parameter."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f'{name} must be true or false, got {value!r}')
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ParameterError(f'{name} must be an integer, got {value!r}')
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f'{name} must be a number, got {value!r}')
        if not math.isfinite(value):
            raise ParameterError(f'{name} must be finite, got {value!r}')
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(f'{name} must be a string, got {value!r}')
        return value
    if isinstance(default, list):
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise ParameterError(f'{name} must be a list of numbers, got {value!r}')
        return [float(v) for v in value]
    return value


def resolve(values: Mapping[str, Any], specs: Mapping[str, ParamSpec]) -> dict[str, Any]:
    """Merge ``values`` over the defaults of ``specs``, type-checked and range-checked.

    Raises:
        ParameterError: for an unknown key, a wrong type or a value out of range.
    """
    unknown = sorted(set(values) - set(specs))
    if unknown:
        raise ParameterError(f'unknown parameter(s): {", ".join(unknown)}')
    out: dict[str, Any] = {}
    for name, spec in specs.items():
        value = _typed(name, values.get(name, spec.default), spec.default)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if spec.min is not None and value < spec.min:
                raise ParameterError(f'{name} must be >= {spec.min}, got {value}')
            if spec.max is not None and value > spec.max:
                raise ParameterError(f'{name} must be <= {spec.max}, got {value}')
        out[name] = value
    return out


def plant_config(values: Mapping[str, Any]) -> tuple[PlantConfig, dict[str, Any]]:
    """Validate plant parameters; return the node-level settings and the full resolved mapping."""
    model = values.get('model', 'pmsm')
    if not isinstance(model, str):
        raise ParameterError(f'model must be a string, got {model!r}')
    cls = model_class(model)
    resolved = resolve(values, _specs(model, cls))
    if resolved['clock_mode'] not in CLOCK_MODES:
        raise ParameterError(
            f'clock_mode must be one of {", ".join(CLOCK_MODES)}; got {resolved["clock_mode"]!r}')
    cfg = PlantConfig(model=model, rate_hz=resolved['rate_hz'], clock_mode=resolved['clock_mode'],
                      command_timeout_s=resolved['command_timeout_s'],
                      lockstep_timeout_s=resolved['lockstep_timeout_s'],
                      joint_prefix=resolved['joint_prefix'],
                      duration_s=resolved['duration_s'],
                      wait_for_commander=resolved['wait_for_commander'],
                      min_subscribers=resolved['min_subscribers'],
                      realtime_priority=resolved['realtime_priority'],
                      model_cls=cls, values=resolved)
    return cfg, resolved


def _section(resolved: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix) + 1:]: v for k, v in resolved.items() if k.startswith(prefix + '.')}


def build_plant(values: Mapping[str, Any]) -> tuple[PlantConfig, PlantSimulator]:
    """Build the simulator from flat plant parameters (see the module docstring).

    Raises:
        ParameterError: naming the first invalid parameter.
    """
    cfg, resolved = plant_config(values)
    cls = cfg.model_cls
    model = cls(cls.params_type(**_section(resolved, 'physics')))
    deadzone = DeadZone(**_section(resolved, 'deadzone'))
    sensors = SensorConfig(**_section(resolved, 'sensors'))
    sim = PlantSimulator(model, deadzone, dt=1.0 / cfg.rate_hz, substeps=resolved['substeps'],
                         sensors=sensors, initial_state=resolved['initial_state'])
    return cfg, sim
