"""The controller node: joint states in, drive command (after the inverse dead-zone) out.

Subscribes ``joint_states``; for every new state it runs the :class:`~dz_control.config.ControlLaw`
(controller, then inverse) and publishes

* ``drive/command`` (``sensor_msgs/JointState``): ``name = [actuated joint]``,
  ``effort = [voltage (V)]``, stamped with the state's stamp, so the plant knows which state the
  command answers (lockstep) and latency is measurable;
* ``controller/analysis`` (``sensor_msgs/JointState`` used as a stamped named vector):
  ``name`` = signal names, ``position`` = values: ``reference``, ``reference_velocity``,
  ``error``, ``effort_desired`` (u before the inverse), ``voltage``, then the controller's
  internals (adaptive estimates...). One message per state, same stamp, so a bag holds all that
  analysis needs.

Each state is answered exactly once (a repeated stamp is ignored and counted; an older stamp
means the plant was reset, so the controller resets too). The sample period is taken from
consecutive stamps. Gains, ``k_dz`` and the dead-zone estimates can be changed at run time; the
controller kind, inverse kind and model are fixed for the node's life.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from sensor_msgs.msg import JointState

from dz_control.config import build_control_law, controller_config, controller_defaults
from dz_control.ros.spinner import DirectSpinner, hot_subscriptions
from dz_plant.errors import ParameterError, report_error
from dz_plant.rt import set_realtime_priority
from dz_plant.ros.qos import STATE_QOS
from dz_plant.ros.cdr import JointStateLayout
from dz_plant.ros.params import SchemaNode
from dz_plant.ros.qos import stamp_to_ns

__all__ = ['ANALYSIS_FIELDS', 'ControllerNode', 'analysis_names', 'main']

#: The first entries of every ``controller/analysis`` message, in order.
ANALYSIS_FIELDS = ('reference', 'reference_velocity', 'error', 'effort_desired', 'voltage')

_DEFAULT_PERIOD_NS = 500_000  # 2 kHz, used for the first sample only


def analysis_names(signals: Mapping[str, Any]) -> list[str]:
    """Names of a ``controller/analysis`` message: :data:`ANALYSIS_FIELDS`, then the
    controller's signals, a signal named like a field prefixed ``controller_`` so that every
    name is unique (a reader keys the values by name)."""
    return list(ANALYSIS_FIELDS) + [f'controller_{k}' if k in ANALYSIS_FIELDS else k
                                    for k in signals]


class ControllerNode(SchemaNode):
    """Dead-zone compensating controller node (see the module docstring).

    Args:
        node_name: Node name (default ``controller``).
        parameter_overrides: Parameters as a mapping or rclpy ``Parameter`` list.
        **kwargs: Passed to :class:`rclpy.node.Node`.

    Raises:
        ParameterError: when a parameter is invalid; the message names it.
    """

    def __init__(self, node_name: str = 'controller',
                 parameter_overrides: Mapping[str, Any] | list[Any] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(node_name, parameter_overrides=parameter_overrides, **kwargs)
        name, _, values = self.declare_selected_schema('controller', 'afrc', controller_defaults)
        self.config = controller_config(values)
        self._values = self.config.values
        self.law, _ = build_control_law(self.config)
        self.command_timeout_s = float(self._values['command_timeout_s'])
        self.actuated_name: str | None = None
        self.answered = 0
        self.duplicates = 0
        self.resets = 0
        self._last_ns: int | None = None
        self._last_wall = time.monotonic()
        self._plant_silent = False

        self._cmd_pub = self.create_publisher(JointState, 'drive/command', STATE_QOS)
        self._analysis_pub = self.create_publisher(JointState, 'controller/analysis', STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(JointState, 'joint_states', self._on_state, STATE_QOS, raw=True)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0, self._watchdog)
        self._state_layout: JointStateLayout | None = None
        self._cmd_layout: JointStateLayout | None = None
        self._analysis_layout: JointStateLayout | None = None
        self.get_logger().info(
            f'controller ready: {name} + {self.law.inverse} inverse, model {self._values["model"]}')

    # -- the loop -----------------------------------------------------------------------------
    def _on_state(self, data: bytes) -> None:
        """One state in raw CDR (the subscription is raw): read through the stream's layout
        when it matches, else deserialized (the first state, or a stream that changed)."""
        layout = self._state_layout
        if layout is not None and layout.matches(data):
            ns = layout.stamp_ns(data)
            position, velocity, _ = layout.values(data)
        else:
            msg = JointStateLayout.decode(data)
            ns = stamp_to_ns(msg.header.stamp)
            position, velocity = tuple(msg.position), tuple(msg.velocity)
            self._state_layout = JointStateLayout(msg.name, len(msg.position),
                                                  len(msg.velocity), len(msg.effort))
            if self.actuated_name is None:
                # Name the command after the plant's actuated joint as the plant publishes
                # it (with any joint prefix), at the index the nominal model gives.
                model = self.law.controller.model
                index = model.actuated_joint if model else 0
                self.actuated_name = msg.name[index] if len(msg.name) > index else ''
                self._cmd_layout = JointStateLayout([self.actuated_name], 0, 0, 1)
        if self._last_ns is not None:
            if ns == self._last_ns:
                self.duplicates += 1
                return
            if ns < self._last_ns:  # the plant was reset: start over
                self.law.reset()
                self.resets += 1
                self._last_ns = None
        dt_ns = ns - self._last_ns if self._last_ns is not None else _DEFAULT_PERIOD_NS
        self._last_ns = ns
        self._last_wall = time.monotonic()
        # [voltage, effort, x_d, x_d', error, *signals] (ControlLaw.compute_values)
        out = self.law.compute_values(ns * 1e-9, np.asarray(position), np.asarray(velocity),
                                      dt_ns * 1e-9)
        # Raw CDR from templates (dz_plant.ros.cdr): a message object cost 8-30 us per publish.
        self._cmd_pub.publish(self._cmd_layout.encode(ns, effort=out[:1]))
        self.answered += 1
        if self._analysis_layout is None:
            names = analysis_names(dict.fromkeys(self.law.signals_names))
            self._analysis_layout = JointStateLayout(names, len(names))
        self._analysis_pub.publish(self._analysis_layout.encode(
            ns, position=[out[2], out[3], out[4], out[1], out[0], *out[5:]]))

    def _watchdog(self) -> None:
        silent = time.monotonic() - self._last_wall > self.command_timeout_s
        if silent != self._plant_silent:
            self._plant_silent = silent
            if silent and self.answered:
                self.get_logger().warning(
                    f'no joint state for {self.command_timeout_s} s: not commanding')
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: controller'
        status.level = DiagnosticStatus.WARN if silent and self.answered else DiagnosticStatus.OK
        status.message = 'plant silent' if silent and self.answered else 'running'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in {
            'answered': self.answered, 'duplicate_states': self.duplicates,
            'resets': self.resets, **self.law.signals()}.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    # -- live parameters -------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Gains, ``k_dz``, the estimates and the timeout are live; the rest is read-only."""
        if not hasattr(self, 'law'):
            return SetParametersResult(successful=True)  # initial declaration
        changes = {p.name: p.value for p in params}
        live_prefixes = ('gains.', 'deadzone.')
        frozen = sorted(k for k in changes if not k.startswith(live_prefixes)
                        and k not in ('k_dz', 'command_timeout_s'))
        if frozen:
            return SetParametersResult(successful=False,
                                       reason=f'read-only while running: {", ".join(frozen)}')
        try:
            config = self.config.with_changes(changes)
            self.law.set_gains(config.gains)
        except (ParameterError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.law.estimate = config.estimate
        self.law.k_dz = float(config.values['k_dz'])
        self.command_timeout_s = float(config.values['command_timeout_s'])
        self.config = config
        self._values = config.values
        return SetParametersResult(successful=True)


def main(args: list[str] | None = None) -> int:
    """Executable ``controller`` / ``dz-controller``.

    Returns:
        0 on shutdown, 2 on invalid parameters.
    """
    rclpy.init(args=args)
    try:
        node = ControllerNode()
    except ParameterError as err:
        rclpy.try_shutdown()
        return report_error('controller', err)
    priority = int(node._values['realtime_priority'])
    if priority > 0:
        why = set_realtime_priority(priority)
        node.get_logger().info(why or f'SCHED_FIFO priority {priority}')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    # Take joint states directly (the executor's per-callback wait-set rebuild costs more than
    # the control law). Busy-poll for busy_poll_s after each state, then block in a wait set:
    # at 2 kHz the loop never blocks, which cut the state-to-command round trip from 386 to
    # 140 us median (measured, loaded host); when the plant stops the process goes idle.
    spinner = DirectSpinner(executor, hot_subscriptions([node], ('joint_states',)),
                            idle_after_s=float(node._values['busy_poll_s']))
    try:
        spinner.spin_until(lambda: not rclpy.ok())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
