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

In realtime (``clock_mode: realtime``) the state subscription is best effort and keeps only the
newest state: the controller never computes on a state older than the newest it holds, and it
counts the states it never saw (``skipped_states``, from the stamp gaps). When the regulated
joint's error exceeds ``following_error_limit`` it faults instead of diverging: it commands
0 V from then on, publishes ``drive/fault`` (``std_msgs/String``, latched), which sends the
plant torque off and ends the run, and its diagnostics go to ERROR.

Time: ``drive/command`` and ``controller/analysis`` carry the answered state's stamp, which is
the plant's sim time (exact, whatever the node's clock). ``diagnostics`` carry the node's ROS
clock: with ``use_sim_time: true`` (dz-run sets it in lockstep; started by hand, set it as for
any ROS node: ``-p use_sim_time:=true``) that is the newest ``/clock`` taken, which the
direct-take spinner takes each housekeeping turn rather than each step
(:mod:`dz_control.ros.spinner`); with ``false`` (realtime) wall time. The watchdog timer runs
on the steady clock: when the plant stops, sim time stops too, and "plant silent" must still
be said.

Each state is answered exactly once (a repeated stamp is ignored and counted; an older stamp
means the plant was reset, so the controller resets too). The sample period is taken from
consecutive stamps. Gains, ``k_dz`` and the dead-zone estimates can be changed at run time; the
controller kind, inverse kind and model are fixed for the node's life.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from dz_control.config import build_control_law, controller_config, controller_defaults
from dz_control.ros.controller_status import ControllerStatus
from dz_control.ros.spinner import DirectSpinner, hot_subscriptions
from dz_plant.errors import EXIT_FAULT, EXIT_OK, ParameterError, report_error
from dz_plant.limits import check_magnitudes
from dz_plant.loop_link import LoopLink
from dz_plant.record_ring import RecordRing, attach_ring, ring_writer
from dz_plant.ros.cdr import JointStateLayout
from dz_plant.ros.executable import handle_help, init_ros
from dz_plant.ros.params import SchemaNode
from dz_plant.ros.qos import FAULT_QOS, REALTIME_QOS, STATE_QOS, stamp_to_ns
from dz_plant.ros.take import create_gid_subscription
from dz_plant.rt import apply_placement, freeze_heap
from dz_plant.signals import as_error, defer_signals, stop_code

__all__ = ['ANALYSIS_FIELDS', 'ControllerNode', 'analysis_names', 'main']

#: The first entries of every ``controller/analysis`` message, in order.
ANALYSIS_FIELDS = ('reference', 'reference_velocity', 'error', 'effort_desired', 'voltage')

_DEFAULT_PERIOD_NS = 500_000  # 2 kHz, used for the first sample only

#: Samples in a row inside the capture band before the limit is armed (0.1 s at 2 kHz); see
#: ControllerNode._check_following_error. "In a row" also means no state skipped between them:
#: a controller that cannot keep up yet (a realtime start, before placement) answers too late
#: for the plant to apply, the drive stays torque off and the error inside the band says
#: nothing. Counted so, the limit armed there, and tripped once the reference left the idle
#: motor: "plant faulted before the run started", |e| = 0.059 and 0.104 against 0.05, 36-44 ms
#: after the plant's first fresh command (2 of 8 realtime starts, 2026-12-17).
CAPTURE_SAMPLES = 200
#: The capture band, as a fraction of the following-error limit. With the whole limit as the
#: band, a controller joining a streaming plant (its first command 2.5 s after the plant's
#: first state, measured) armed the limit on the way in and its pull-in overshoot tripped it:
#: |e| = 0.0509 and 0.053 against 0.05 before the run's sample 0, 2 of 8 realtime starts today.
#: Tracking is 1e-4 of the limit's scale (PMSM) or converges inside it, so a tenth is reached.
CAPTURE_BAND = 0.1


def analysis_names(signals: Mapping[str, Any]) -> list[str]:
    """Names of a ``controller/analysis`` message: :data:`ANALYSIS_FIELDS`, then the
    controller's signals, a signal named like a field prefixed ``controller_`` so that every
    name is unique (a reader keys the values by name)."""
    return list(ANALYSIS_FIELDS) + [f'controller_{k}' if k in ANALYSIS_FIELDS else k
                                    for k in signals]


class ControllerNode(ControllerStatus, SchemaNode):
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
        check_magnitudes(self.config.values)  # as a live change is (_on_set_parameters)
        self._values = self.config.values
        self.law, _ = build_control_law(self.config)
        # One sample now, then start over: the first call loads the compiled kernels (hundreds
        # of ms), which must not delay the answer to the plant's first state.
        n = len(self.config.model.joint_names)
        self.law.compute_values(0.0, np.zeros(n), np.zeros(n), _DEFAULT_PERIOD_NS * 1e-9)
        self.law.reset()
        self.command_timeout_s = float(self._values['command_timeout_s'])
        self.realtime = self._values['clock_mode'] == 'realtime'
        self.following_error_limit = float(self._values['following_error_limit'])
        self.capture_timeout_ns = int(float(self._values['capture_timeout_s']) * 1e9)
        # The joint names come from the configuration (the nominal model's, with the plant's
        # joint_prefix), never from the first message: a state named otherwise is rejected.
        model = self.config.model
        prefix = str(self._values['joint_prefix'])
        self.joint_names = [prefix + j for j in model.joint_names]
        self.actuated_name = self.joint_names[model.actuated_joint]
        self.answered = 0
        self.duplicates = 0
        self.resets = 0
        self.skipped_states = 0   # realtime: states never computed on (stamp gaps)
        self.fault: str | None = None
        self.rejected_states = 0  # malformed or non-finite states, never computed on
        self.internal_resets = 0  # non-finite outputs: the controller's state started over
        self._joints = len(self.config.model.joint_names)
        self._rejected_seen = self._resets_seen = 0  # as of the last diagnostics
        self._captured = 0        # samples in a row inside the following-error limit
        self._phase_ns: int | None = None  # stamp of the first state since the start or reset
        self.placement: list[str] | None = None
        self._period_ns: int | None = None   # smallest stamp step seen: the plant's period
        self._last_ns: int | None = None
        self._last_wall = time.monotonic()
        self._plant_silent = False
        self._final_sent = False
        #: In-process runs: called with each analysis message's CDR bytes as it is published,
        #: so dz-run's collector in the same process need not take it back from DDS (the
        #: take and its poll cost ~7 us a step, measured in lockstep).
        self.analysis_sink: Callable[[bytes], None] | None = None
        #: In-process live view (``dz_control.ros.live.tap``): called with each command's and
        #: each analysis message's CDR bytes as they are published.
        self.command_tap: Callable[[bytes], None] | None = None
        self.analysis_tap: Callable[[bytes], None] | None = None
        # The last command and analysis sample sent (CDR), for the live view's last frame:
        # a store each, where a tap called every step cost the lockstep loop 2-3% of its
        # steps/s (dz_control/ros/live/shared.py).
        self.last_command: bytes | None = None
        self.last_analysis: bytes | None = None
        #: Realtime: the rings dz-run's recorder reads this process's commands and analysis
        #: from (``record_ring_*``; dz_plant/record_ring.py), instead of DDS deliveries. They
        #: are fed through the taps: a realtime controller has no live view in its process.
        self._rings: list[RecordRing] = []
        for param, tap in (('record_ring_command', 'command_tap'),
                           ('record_ring_analysis', 'analysis_tap')):
            if self.realtime and self._values[param]:
                ring = attach_ring(self._values[param], param)
                self._rings.append(ring)
                setattr(self, tap, ring_writer(ring))

        self._cmd_pub = self.create_publisher(JointState, 'drive/command', STATE_QOS)
        self._analysis_pub = self.create_publisher(JointState, 'controller/analysis', STATE_QOS)
        self._fault_pub = self.create_publisher(String, 'drive/fault', FAULT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # Raw, with each state's publisher GID: the controller follows one plant (_on_state).
        self.foreign_states = 0   # states of another joint_states publisher, not answered
        self._plant_gid: bytes | None = None
        self._foreign_seen = 0
        #: Realtime: the private pipes to the plant (``loop_link``; dz_plant/loop_link.py):
        #: states come in over them (:meth:`take_linked_states`) and commands go out over them
        #: as well as on DDS; joint_states is then not subscribed (no DDS delivery to this
        #: process on the loop's CPU).
        self.link = (LoopLink.from_parameter(str(self._values['loop_link']))
                     if self.realtime else None)
        if self.link is None:
            create_gid_subscription(self, JointState, 'joint_states', self._on_state,
                                    REALTIME_QOS if self.realtime else STATE_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0, self._watchdog, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._state_layout: JointStateLayout | None = None
        self._cmd_layout = JointStateLayout([self.actuated_name], 0, 0, 1)
        self._analysis_layout: JointStateLayout | None = None
        self.get_logger().info(
            f'controller ready: {name} + {self.law.inverse} inverse, model {self._values["model"]}'
            f', {self._values["clock_mode"]}')

    # -- the loop -----------------------------------------------------------------------------
    def _on_state(self, data: bytes, info: Mapping[str, Any]) -> None:
        """One state in raw CDR (the subscription is raw): read through the stream's layout
        when it matches, else deserialized (the first state, or a stream that changed).

        The controller follows one plant: the publisher (GID) of the states it computes on.
        A state of another publisher is counted (``foreign_states``) and not answered, until
        that plant has been silent for ``command_timeout_s``."""
        publisher = info.get('publisher_gid')
        if (publisher != self._plant_gid and self._plant_gid is not None
                and publisher is not None
                and time.monotonic() - self._last_wall <= self.command_timeout_s):
            self.foreign_states += 1
            if self.foreign_states <= 5 or self.foreign_states % 1000 == 0:
                self.get_logger().warning(
                    f'state #{self.foreign_states} from another joint_states publisher '
                    f'({publisher.hex()}; the plant is {self._plant_gid.hex()}): not answered')
            return
        layout = self._state_layout
        n = self._joints
        if layout is not None and layout.matches(data):
            ns, position, velocity, _ = layout.read(data)
        else:
            try:
                msg = JointStateLayout.decode(data)
            except Exception as err:  # noqa: BLE001 - a malformed message is rejected, not fatal
                self._reject(f'undecodable joint state: {err}')
                return
            ns = stamp_to_ns(msg.header.stamp)
            position, velocity = tuple(msg.position), tuple(msg.velocity)
            if len(position) < n or len(velocity) < n:
                self._reject(f'joint state with {len(position)} positions and {len(velocity)} '
                             f'velocities; the {self._values["model"]} model needs {n} of each')
                return
            if list(msg.name[:n]) != self.joint_names:
                self._reject(f'joint state names {list(msg.name)} are not the configured '
                             f'{self.joint_names} (model {self._values["model"]}, '
                             f'joint_prefix {self._values["joint_prefix"]!r})')
                return
            self._state_layout = JointStateLayout(msg.name, len(msg.position),
                                                  len(msg.velocity), len(msg.effort))
        isfinite = math.isfinite
        if not all(map(isfinite, position[:n])) or not all(map(isfinite, velocity[:n])):
            self._reject('non-finite joint state (NaN or Inf): not computed on')
            return
        if self._last_ns is not None:
            if ns == self._last_ns:
                self.duplicates += 1
                return
            if ns < self._last_ns:  # the plant was reset: start over
                self.law.reset()
                self.resets += 1
                self.skipped_states = 0
                # After a reset the reference starts at the state (error 0; every scenario's
                # limit is 10x or more its initial error): armed at once.
                self._captured = CAPTURE_SAMPLES
                self._phase_ns = None
                self._last_ns = None
        dt_ns = ns - self._last_ns if self._last_ns is not None else _DEFAULT_PERIOD_NS
        if self._last_ns is not None:
            # The plant's period is the smallest stamp step seen; a larger step skipped states
            # (realtime: the newest-only reader dropped them while we computed).
            if self._period_ns is None or dt_ns < self._period_ns:
                self._period_ns = dt_ns
            skipped = max(round(dt_ns / self._period_ns) - 1, 0)
            self.skipped_states += skipped
            if skipped and self._captured < CAPTURE_SAMPLES:
                self._captured = 0   # not keeping up: not captured yet (CAPTURE_SAMPLES)
        self._last_ns = ns
        self._last_wall = time.monotonic()
        self._plant_gid = publisher  # the plant followed: this state is computed on
        # [voltage, effort, x_d, x_d', error, *signals] (ControlLaw.compute_values)
        out = self.law.compute_values(ns * 1e-9, position, velocity,
                                      dt_ns * 1e-9)
        if self.fault is not None and not self.realtime:
            return  # lockstep after a fault: no more answers, so the plant takes no more steps
        if not math.isfinite(out[0]) or not math.isfinite(out[1]):
            # A non-finite internal state (e.g. an estimate driven to overflow): start the
            # adaptive part over from its initial values instead of poisoning the run.
            self.law.reset()
            self.internal_resets += 1
            self.get_logger().warning(f'non-finite control output at t = {ns * 1e-9:.4f} s: '
                                      f'controller state reset (#{self.internal_resets})')
            self._send_command(self._cmd_layout.encode(ns, effort=(0.0,)))  # a safe answer
            return
        self._check_following_error(out[4], ns)
        # Raw CDR from templates (dz_plant.ros.cdr): a message object cost 8-30 us per publish.
        self._send_command(
            self._cmd_layout.encode(ns, effort=out[:1] if self.fault is None else (0.0,)))
        self.answered += 1
        if self._analysis_layout is None:
            names = analysis_names(dict.fromkeys(self.law.signals_names))
            self._analysis_layout = JointStateLayout(names, len(names))
        data = self._analysis_layout.encode(
            ns, position=[out[2], out[3], out[4], out[1], out[0], *out[5:]])
        self._analysis_pub.publish(data)
        self.last_analysis = data
        if self.analysis_sink is not None:
            self.analysis_sink(data)
        if self.analysis_tap is not None:
            self.analysis_tap(data)

    def _send_command(self, command: bytes) -> None:
        """A command's raw CDR to the plant: over the link first (the plant waits for it),
        then on DDS for everyone else, then to the tap."""
        if self.link is not None:
            self.link.send(command)
        self._cmd_pub.publish(command)
        self.last_command = command
        if self.command_tap is not None:
            self.command_tap(command)

    def take_linked_states(self) -> int:
        """Realtime on the link: compute on the newest state that came over it (the older
        ones are skipped, counted from their stamps as on DDS); returns how many came."""
        states = self.link.receive() if self.link is not None else []
        if states:
            self._on_state(states[-1], {'publisher_gid': None})
        return len(states)

    def destroy_node(self) -> None:
        """Detach from the record rings (dz-run, which made them, removes them) and close the
        link."""
        for ring in self._rings:
            ring.close()
        if self.link is not None:
            self.link.close()
        super().destroy_node()

    def _reject(self, why: str) -> None:
        self.rejected_states += 1
        if self.rejected_states <= 5 or self.rejected_states % 1000 == 0:
            self.get_logger().warning(f'rejected state #{self.rejected_states}: {why}')

    def _check_following_error(self, error: float, ns: int) -> None:
        """Trip when ``|error|`` leaves ``following_error_limit`` once the loop has captured
        the reference (inside :data:`CAPTURE_BAND` of the limit for :data:`CAPTURE_SAMPLES`
        samples in a row), or at once when the error is not finite.

        Why the capture: a drive monitors the following error while it is enabled. A
        controller that joins a plant streaming with torque off (or whose first samples run
        before the loop is placed) sees the reference run away from a motor that is not yet
        driven; that is not a loop that cannot keep up, and tripping there made every
        realtime start fault (measured: |e| = 0.2-0.5 rad at t = 0.5-2.3 s before the first
        fresh command). After a reset the reference starts at the state: armed at once. A loop
        that never captures (a rogue owning the drive, a law of the wrong sign) trips once it
        has been outside the limit ``capture_timeout_s`` after its first state.
        """
        limit = self.following_error_limit
        if self.fault is not None or limit <= 0.0:
            return
        if self._phase_ns is None:
            self._phase_ns = ns
        size = abs(error)
        if size <= limit * CAPTURE_BAND:
            self._captured = min(self._captured + 1, CAPTURE_SAMPLES)
            return
        if size <= limit:
            if self._captured < CAPTURE_SAMPLES:
                self._captured = 0  # still pulling in: not captured yet
            return
        if self._captured >= CAPTURE_SAMPLES or not math.isfinite(size):
            self._trip(f'following error |e| = {size:.6g} > following_error_limit = '
                       f'{limit:g} at t = {ns * 1e-9:.4f} s')
        elif ns - self._phase_ns > self.capture_timeout_ns:
            self._trip(f'following error |e| = {size:.6g} > following_error_limit = '
                       f'{limit:g} at t = {ns * 1e-9:.4f} s: the loop never captured the '
                       f'reference within capture_timeout_s = {self.capture_timeout_ns / 1e9:g} s')
        else:
            self._captured = 0

    def _trip(self, reason: str) -> None:
        """Fault instead of diverging: 0 V from now on, and drive/fault to the plant."""
        self.fault = reason
        self.get_logger().error(f'fault: {reason}; commanding 0 V and torque off')
        self._fault_pub.publish(String(data=reason))
        self.publish_diagnostics()

    # -- live parameters -------------------------------------------------------------------
    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Gains, ``k_dz``, the estimates and the timeout are live; the rest is read-only,
        but ``use_sim_time``, which rclpy's ``TimeSource`` handles (and checks) itself."""
        if not hasattr(self, 'law'):
            return SetParametersResult(successful=True)  # initial declaration
        changes = {p.name: p.value for p in params if p.name != 'use_sim_time'}
        if not changes:
            return SetParametersResult(successful=True)
        live_prefixes = ('gains.', 'deadzone.')
        frozen = sorted(k for k in changes if not k.startswith(live_prefixes)
                        and k not in ('k_dz', 'command_timeout_s'))
        if frozen:
            return SetParametersResult(successful=False,
                                       reason=f'read-only while running: {", ".join(frozen)}')
        try:
            config = self.config.with_changes(changes)
            check_magnitudes(config.values, changes)  # |x| <= 1e9 and finite, as in a file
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
        0 on shutdown, 2 on invalid parameters, 4 after a following-error fault, 130 / 143
        when SIGINT / SIGTERM stopped it.
    """
    if handle_help(args, 'dz-controller', 'controller', __doc__, controller_defaults()):
        return EXIT_OK
    try:
        init_ros(args)
        node = ControllerNode()
    except (ParameterError, KeyboardInterrupt) as err:
        rclpy.try_shutdown()
        return report_error('controller', as_error(err))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    placed = {'n': 0, 'at': 0.0}
    loop_tid = threading.get_native_id()

    def place() -> None:
        # At the first state (the plant matched), and twice more 0.5 s apart: discovery
        # creates DDS threads after the first placement.
        now = time.monotonic()
        if node.realtime and node.answered and placed['n'] < 3 and now - placed['at'] > 0.5:
            v = node._values
            notes = apply_placement([loop_tid], int(v['realtime_priority']),
                                    int(v['dds_priority']), int(v['cpu']))
            if notes and notes != node.placement:
                node.get_logger().warning('realtime placement refused, running anyway: '
                                          + '; '.join(notes))
            node.placement = notes
            placed['n'] += 1
            placed['at'] = now

    # Take joint states directly (the executor's per-callback wait-set rebuild costs more than
    # the control law). Lockstep: busy-poll for busy_poll_s after each state, then block in a
    # wait set: at 2 kHz the loop never blocks, which cut the state-to-command round trip from
    # 386 to 140 us median (measured, loaded host). Realtime: always block (the loop shares a
    # CPU with the plant under SCHED_FIFO, where polling would starve it).
    idle_after = 0.0 if node.realtime else float(node._values['busy_poll_s'])
    if node.realtime:
        freeze_heap()
    # Housekeeping (timers, parameter services) every 250 ms in realtime, where it holds the
    # shared CPU above the plant's tick: the watchdog is called directly and the executor
    # gets a turn only for a service request (only_when_ready). Each turn was an executor
    # spin (560 us empty), and the 1 Hz one with the diagnostics made the plant's tick late
    # by 1-2 ms once a second (67 such jumps in a 30 s run, each within 0.5 ms of a controller
    # diagnostics message; 2026-12-17). Every 50 ms the turns had made the late ticks come in
    # bursts 50 ms apart (15 s runs). A thread of its own for the executor was tried: its GIL
    # hand-offs to the FIFO loop thread cut the states answered to 1,572 and 106 a second
    # against 2,000 (3 of 3 runs faulted).
    # Lockstep: every 10 ms.
    spinner = DirectSpinner(executor, hot_subscriptions([node], ('joint_states',)),
                            housekeeping_s=0.25 if node.realtime else 0.01,
                            idle_after_s=idle_after,
                            pollers=[node.take_linked_states] if node.link is not None else [],
                            wait=node.link.wait if node.link is not None else None,
                            only_when_ready=node.realtime)
    stopped = EXIT_OK
    try:
        spinner.spin_until(lambda: not rclpy.ok(), place, check_every_s=0.05)
    except KeyboardInterrupt as err:  # SIGINT / SIGTERM (dz_plant.signals): 130 / 143
        stopped = stop_code(err)
    except ExternalShutdownException:
        pass
    finally:
        defer_signals()  # a second signal must not cut the teardown short
        try:
            node.publish_diagnostics(final=True)  # the counters of the whole run, for dz-run
            node._diag_pub.wait_for_all_acked(Duration(seconds=0.5))
        except Exception:  # noqa: BLE001 - the context is already shut down
            pass
        code = EXIT_FAULT if node.fault else stopped
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
