"""Controller parameters: the flat schema the controller node declares, and the control law.

Flat names (ROS parameters of the ``controller`` node, ``controller:`` section of the scenario
files):

* ``controller`` (pd_gravity | pddz | backstepping | arc | afrc), ``inverse`` (none | nonsmooth |
  smooth), ``k_dz`` (1/(N m)), ``model`` (the nominal model, for model-based terms),
  ``regulated_joint`` (index of the joint the reference applies to), ``command_timeout_s``;
* ``deadzone.m_p``, ``deadzone.b_p``, ``deadzone.m_n``, ``deadzone.b_n``: the *estimates* used
  by the inverse;
* ``reference.kind`` (multisine | setpoint), ``reference.offset``, ``reference.amplitudes``,
  ``reference.frequencies``, ``reference.phases``;
* ``gains.<field>`` for every field of the controller's gain dataclass.

:class:`ControlLaw` is what runs each sample, in the node and offline alike: controller, then
inverse, giving the voltage command.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dz_control.controllers import CONTROLLER_NAMES, Controller, MeasuredState, controller_class
from dz_control.controllers.base import CompiledController
from dz_control.kernels.compiled import BUILTIN, CompiledLaw, compile_law
from dz_control.kernels.control import CONTROLLER_IDS, CS_SIZE, STATUS_LAYOUT
from dz_control.packing import new_output, pack_control, signal_names
from dz_control.inverse import INVERSE_KINDS, DeadZoneEstimate, apply_inverse
from dz_control.reference import MultiSine, ReferenceSample, SetPoint, make_reference
from dz_plant.config import ParamSpec, resolve
from dz_plant.errors import ParameterError
from dz_plant.models import MODEL_NAMES, PlantModel, make_model

__all__ = ['ControlLaw', 'ControlOutput', 'ControllerConfig', 'build_control_law',
           'controller_config', 'controller_defaults']


def controller_defaults(controller: str = 'afrc') -> dict[str, ParamSpec]:
    """Every controller-node parameter for ``controller`` with default and description.

    Raises:
        ParameterError: if ``controller`` is not a registered controller.
    """
    return _specs(controller, controller_class(controller))


def _specs(controller: str, cls: type[Controller]) -> dict[str, ParamSpec]:
    # Built once per controller (the table is constant; ParamSpec is frozen): rebuilding it for
    # each run of a 1,000-run batch cost ~0.5 s of its ~5 s (profiled).
    return dict(_spec_table(controller, cls))


@functools.lru_cache(maxsize=None)
def _spec_table(controller: str, cls: type[Controller]) -> dict[str, ParamSpec]:
    est = DeadZoneEstimate()
    ref = MultiSine()
    specs: dict[str, ParamSpec] = {
        'controller': ParamSpec(controller, 'control law, selects the gains.* schema: '
                                f'{", ".join(CONTROLLER_NAMES)}, an installed plug-in '
                                '(dz_servo.controllers) or package.module:Class [unitless]'),
        'inverse': ParamSpec('smooth', 'inverse dead-zone compensation: '
                             f'{", ".join(INVERSE_KINDS)} [unitless]'),
        'k_dz': ParamSpec(100.0, 'smooth inverse shape gain k_dz [1/(N m)]', 1e-9, 1e9),
        'model': ParamSpec('pmsm', 'nominal plant model of the model-based terms (gravity, '
                           f'inertia): {", ".join(MODEL_NAMES)}, a plug-in '
                           '(dz_servo.models) or package.module:Class [unitless]'),
        'regulated_joint': ParamSpec(0, 'index of the joint that tracks the reference '
                                     '[unitless]', 0, 16),
        'joint_prefix': ParamSpec('', 'prefix of the joint names the plant publishes (the '
                                  "plant's joint_prefix); states named otherwise are rejected "
                                  '[unitless]'),
        'command_timeout_s': ParamSpec(
            0.5, 'stop commanding when no joint state arrived for this long [s]', 0.0, 3600.0),
        'clock_mode': ParamSpec(
            'realtime', "the plant's clock mode (the plant's default too): lockstep (every state answered, reliable "
            'queue) or realtime (the newest state only, best effort; skipped states counted) '
            '[unitless]'),
        'following_error_limit': ParamSpec(
            0.0, 'fault when |error| of the regulated joint exceeds this; the controller then '
            'commands 0 V and publishes drive/fault, and the plant goes torque off and ends the '
            'run (0 = no limit) [rad; m for a cart]', 0.0, 1e6),
        'capture_timeout_s': ParamSpec(
            5.0, 'the following-error limit is armed once the loop has captured the reference '
            '(200 samples in a row inside a tenth of it) or at a plant reset; a loop still '
            'outside it this long after its first state faults as well (a loop that never '
            'captures: a rogue owning the drive, a law of the wrong sign). A realtime '
            "controller's first command came 2.5 s after the plant's first state, measured "
            '[s]', 0.1, 3600.0),
        'realtime_priority': ParamSpec(
            85, 'realtime executable: SCHED_FIFO priority of the loop thread, above the '
            "plant's DDS threads (84) and tick (80) on the shared CPU (0 = normal scheduling "
            'for every thread), see dz_plant/rt.py [unitless]', 0, 99),
        'dds_priority': ParamSpec(
            90, 'realtime executable: SCHED_FIFO priority of the DDS and other threads, above '
            'the loop thread [unitless]', 0, 99),
        'cpu': ParamSpec(
            -1, "realtime executable: the CPU every thread is pinned to, the plant's (-1 = the "
            'last CPU, -2 = no pinning) [unitless]', -2, 4095),
        'record_ring_command': ParamSpec(
            '', 'realtime: the shared-memory ring (dz_plant/record_ring.py) each published '
            "command is also written to, for dz-run's recorder; '' = none (dz-run sets it) "
            '[unitless]'),
        'loop_link': ParamSpec(
            '', 'realtime: the two inherited pipe ends "READ_FD,WRITE_FD" of the private link to the plant (dz_plant/loop_link.py): states come in and commands go out over it, and joint_states is not subscribed; '' = DDS (dz-run sets it) [unitless]'),
        'record_ring_analysis': ParamSpec(
            '', 'realtime: the ring each controller/analysis message is also written to, '
            "for dz-run's recorder and summary; '' = none (dz-run sets it) [unitless]"),
        'busy_poll_s': ParamSpec(
            0.002, 'lockstep executable: busy-poll joint_states this long after each state '
            'before blocking; 0 = always block. In realtime the loop always blocks: a '
            'FIFO poller would starve the plant on the shared CPU [s]', 0.0, 10.0),
        'deadzone.m_p': ParamSpec(est.m_p, 'estimated right slope m_p of the dead-zone, for the '
                                  f'inverse {_SLOPE}'),
        'deadzone.b_p': ParamSpec(est.b_p, 'estimated right breakpoint b_p of the dead-zone, '
                                  'for the inverse [V]'),
        'deadzone.m_n': ParamSpec(est.m_n, 'estimated left slope m_n of the dead-zone, for the '
                                  f'inverse {_SLOPE}'),
        'deadzone.b_n': ParamSpec(est.b_n, 'estimated left breakpoint b_n of the dead-zone, '
                                  'for the inverse [V]'),
        'reference.kind': ParamSpec('multisine', 'reference trajectory of the regulated joint: '
                                    'multisine or setpoint [unitless]'),
        'reference.offset': ParamSpec(ref.offset, 'reference offset / set point '
                                      '[rad; m for a cart]'),
        'reference.amplitudes': ParamSpec(list(ref.amplitudes),
                                          'multisine amplitudes [rad; m for a cart]'),
        'reference.frequencies': ParamSpec(list(ref.frequencies),
                                           'multisine angular frequencies [rad/s]'),
        'reference.phases': ParamSpec(list(ref.phases), 'multisine phases [rad]'),
    }
    gains = cls.params_type()
    for f in dataclasses.fields(gains):
        default = getattr(gains, f.name)
        specs[f'gains.{f.name}'] = ParamSpec(
            [float(v) for v in default] if isinstance(default, tuple) else default,
            f.metadata.get('doc', f.name), f.metadata.get('min'), f.metadata.get('max'))
    return {name: dataclasses.replace(spec, read_only=not (name in _LIVE or name.startswith(
        ('gains.', 'deadzone.')))) for name, spec in specs.items()}


#: The controller parameters a running node takes (and gains.*, deadzone.*); every other one
#: is read once, at start (read_only).
_LIVE = frozenset({'k_dz', 'command_timeout_s'})
_SLOPE = '[N m/V; N/V for the cart, 1/V for the delay examples]'


@dataclass(frozen=True)
class ControllerConfig:
    """A controller section resolved once: every value typed, range-checked and built.

    Attributes:
        controller: The ``controller`` name.
        cls: The controller class it names.
        specs: The schema of this controller (what the node declares).
        values: The resolved flat parameters (defaults filled in).
        gains: The controller's gain dataclass.
        model: The nominal model for model-based terms.
        estimate: The dead-zone estimates of the inverse.
        reference: The reference trajectory.
    """

    controller: str
    cls: type[Controller]
    specs: dict[str, ParamSpec]
    values: dict[str, Any]
    gains: Any
    model: PlantModel
    estimate: DeadZoneEstimate
    reference: MultiSine | SetPoint

    @property
    def inverse(self) -> str:
        """The inverse kind (``none``, ``nonsmooth``, ``smooth``)."""
        return self.values['inverse']

    def with_changes(self, changes: Mapping[str, Any]) -> ControllerConfig:
        """The same controller with some values changed, validated like the file's values.

        Raises:
            ParameterError: naming the first invalid value (``self`` is unchanged).
        """
        return _resolve(self.controller, self.cls, self.specs, {**self.values, **changes})


def controller_config(values: Mapping[str, Any]) -> ControllerConfig:
    """Resolve a flat controller section (``controller:`` of a scenario file) once.

    Raises:
        ParameterError: naming the first invalid parameter.
    """
    name = values.get('controller', 'afrc')
    if not isinstance(name, str):
        raise ParameterError(f'controller must be a string, got {name!r}')
    cls = controller_class(name)
    return _resolve(name, cls, _specs(name, cls), values)


def _resolve(name: str, cls: type[Controller], specs: dict[str, ParamSpec],
             values: Mapping[str, Any]) -> ControllerConfig:
    resolved = resolve(values, specs)
    if resolved['inverse'] not in INVERSE_KINDS:
        raise ParameterError(
            f'inverse must be one of {", ".join(INVERSE_KINDS)}; got {resolved["inverse"]!r}')
    if resolved['clock_mode'] not in ('lockstep', 'realtime'):
        raise ParameterError(
            f"clock_mode must be lockstep or realtime; got {resolved['clock_mode']!r}")
    model = make_model(resolved['model'])
    if resolved['regulated_joint'] >= len(model.joint_names):
        raise ParameterError(
            f'regulated_joint must be < {len(model.joint_names)} for model '
            f'{resolved["model"]!r}, got {resolved["regulated_joint"]}')
    if not math.isfinite(resolved['reference.offset']):
        raise ParameterError('reference.offset must be finite')
    # Vector gains are tuples in the dataclasses and lists in ROS parameters.
    gains = cls.params_type(**{k: tuple(v) if isinstance(v, list) else v
                               for k, v in _section(resolved, 'gains').items()})
    reference = make_reference(resolved['reference.kind'], resolved['reference.offset'],
                               resolved['reference.amplitudes'],
                               resolved['reference.frequencies'], resolved['reference.phases'])
    return ControllerConfig(controller=name, cls=cls, specs=specs, values=resolved, gains=gains,
                            model=model, estimate=DeadZoneEstimate(**_section(resolved, 'deadzone')),
                            reference=reference)


@dataclass(frozen=True)
class ControlOutput:
    """One sample of the control law.

    Attributes:
        voltage: Command to the amplifier after the inverse (V).
        effort: Desired effort before the inverse, ``u`` (N m or N).
        reference: The reference sample used (its ``acceleration`` is not reported by the
            compiled laws: NaN).
        error: Tracking error of the regulated joint, ``x - x_d``.
        signals: Controller internals for analysis (estimates...).
    """

    voltage: float
    effort: float
    reference: ReferenceSample
    error: float
    signals: dict[str, float]


class ControlLaw:
    """Controller + inverse dead-zone + reference: measured state in, voltage out.

    A built-in controller, or a plug-in with a kernel (a
    :class:`~dz_control.controllers.base.CompiledController`), runs as one kernel call per
    sample (``kernels.step``, :func:`dz_control.kernels.control.control_step` for the
    built-ins, on :attr:`cc`, :attr:`cs`, :attr:`out`; the state block is shared with the
    controller object); a controller written in Python runs its own ``step``, with the same
    reference and inverse kernels.

    Args:
        controller: The control law computing the desired effort.
        inverse: Inverse kind (see :data:`dz_control.inverse.INVERSE_KINDS`).
        estimate: Dead-zone estimates for the inverse.
        k_dz: Smooth inverse shape gain (1/(N m)).
        reference: Reference trajectory (``sample(t)``).
        regulated_joint: Joint index the reference applies to.
    """

    def __init__(self, controller: Controller, inverse: str, estimate: DeadZoneEstimate,
                 k_dz: float, reference: MultiSine | SetPoint, regulated_joint: int = 0) -> None:
        if inverse not in INVERSE_KINDS:
            raise ParameterError(
                f'inverse must be one of {", ".join(INVERSE_KINDS)}; got {inverse!r}')
        self.controller = controller
        self.inverse = inverse
        self._estimate = estimate
        self._k_dz = float(k_dz)
        self.reference = reference
        self.regulated_joint = int(regulated_joint)
        builtin = controller.name in CONTROLLER_IDS and type(controller) is controller_class(
            controller.name)
        plugin = isinstance(controller, CompiledController) and type(controller).in_loop
        #: The law's kernels (step, loop, loops; :mod:`dz_control.kernels.compiled`): the
        #: built-ins', a plug-in's own compiled in, or None for a controller in Python.
        self.kernels: CompiledLaw | None = (BUILTIN if builtin else
                                             compile_law(type(controller).kernel) if plugin
                                             else None)
        #: True when the law runs on kernels (every built-in one, a plug-in with a kernel).
        self.compiled = self.kernels is not None
        self._names: tuple[str, ...] = ()
        #: The compiled law's signal names, in the order of its output block.
        if self.compiled:
            self._pack()
            self.cs = getattr(controller, 'state', np.zeros(CS_SIZE))
            self.out = new_output(self.cc)
            self._names = signal_names(controller)

    def _pack(self) -> None:
        self.cc, _ = pack_control(self)

    @property
    def estimate(self) -> DeadZoneEstimate:
        """The inverse's dead-zone estimates; assigning takes effect from the next sample."""
        return self._estimate

    @estimate.setter
    def estimate(self, estimate: DeadZoneEstimate) -> None:
        self._estimate = estimate
        if self.compiled:
            self._pack()

    @property
    def k_dz(self) -> float:
        """The smooth inverse's shape gain (1/(N m))."""
        return self._k_dz

    @k_dz.setter
    def k_dz(self, value: float) -> None:
        self._k_dz = float(value)
        if self.compiled:
            self._pack()

    def set_gains(self, gains: Any) -> None:
        """Replace the controller's gains at run time (validated; estimates kept)."""
        self.controller.set_params(gains)
        if self.compiled:
            self._pack()

    def reset(self) -> None:
        """Reset the controller's internal state."""
        self.controller.reset()

    def compute_values(self, t: float, position: np.ndarray, velocity: np.ndarray,
                       dt: float) -> list[float]:
        """One sample as a flat list: ``[voltage (V), effort u, x_d, x_d', error]`` then the
        controller's signals in :attr:`signals_names` order (the nodes' fast path).

        Raises:
            ParameterError: when the measurement has fewer positions than the law reads.
        """
        position = np.asarray(position, dtype=float)
        velocity = np.asarray(velocity, dtype=float)
        if not self.compiled:
            ref = self.reference.sample(t)
            u = float(self.controller.step(MeasuredState(t, position, velocity), ref, dt))
            v = float(apply_inverse(self.inverse, u, self._estimate, self._k_dz))
            error = float(position[self.regulated_joint] - ref.position)
            signals = self.controller.signals()
            self._names = tuple(signals)
            return [v, u, ref.position, ref.velocity, error, *map(float, signals.values())]
        if self.kernels.step(self.cc, self.cs, float(t), position, velocity, float(dt),
                             self.out) & STATUS_LAYOUT:
            raise ParameterError(f'controller {self.controller.name}: the measurement has '
                                 f'{len(position)} positions, fewer than the law reads')
        return self.out.tolist()

    def compute(self, t: float, position: np.ndarray, velocity: np.ndarray,
                dt: float) -> ControlOutput:
        """Run one sample: reference, controller, inverse.

        Args:
            t: Sample time of the measurement (s).
            position: Measured joint positions.
            velocity: Measured joint velocities.
            dt: Sample period (s).
        """
        o = self.compute_values(t, position, velocity, dt)
        return ControlOutput(voltage=o[0], effort=o[1],
                             reference=ReferenceSample(o[2], o[3], math.nan), error=o[4],
                             signals=dict(zip(self._names, o[5:])))

    @property
    def signals_names(self) -> tuple[str, ...]:
        """The names of the law's signals, in output order (a Python controller's: those of
        its last step)."""
        return self._names

    def signals(self) -> dict[str, float]:
        """The controller's signals of the last sample."""
        if not self.compiled:
            return self.controller.signals()
        return dict(zip(self._names, self.out[5:].tolist()))


def _section(resolved: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix) + 1:]: v for k, v in resolved.items() if k.startswith(prefix + '.')}


def build_control_law(values: Mapping[str, Any] | ControllerConfig,
                      ) -> tuple[ControlLaw, dict[str, Any]]:
    """Build the control law from a controller section (flat values or resolved).

    Returns:
        The control law and the resolved parameter mapping (defaults filled in).

    Raises:
        ParameterError: naming the first invalid parameter.
    """
    cfg = values if isinstance(values, ControllerConfig) else controller_config(values)
    law = ControlLaw(cfg.cls(cfg.gains, cfg.model), cfg.inverse, cfg.estimate,
                     cfg.values['k_dz'], cfg.reference, cfg.values['regulated_joint'])
    return law, cfg.values
