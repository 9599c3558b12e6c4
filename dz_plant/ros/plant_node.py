"""The plant node: a sampled servo drive with a dead-zone, publishing emulated sensors.

Topics (relative names, so namespaces and remapping work):

* publishes ``joint_states`` (``sensor_msgs/JointState``): stamp = sample time ``k dt``, joint
  names, quantized positions, differenced velocities, torque sensor effort;
* subscribes ``drive/command`` (``sensor_msgs/JointState``): ``name = [actuated joint]``,
  ``effort = [amplifier input voltage (V)]``, ``header.stamp`` = the stamp of the state it answers;
* publishes ``diagnostics`` (about 1 Hz) and, in lockstep, ``/clock``.

Time: in lockstep the plant is the clock source. It publishes ``/clock`` = ``k dt`` before
state ``k``, and every stamp it publishes (states, diagnostics) is that sim time, taken from its
simulator rather than from its own ROS clock: with ``use_sim_time: true`` its ``TimeSource``
would subscribe to its own ``/clock`` and be one step behind at best. So the plant needs no
``use_sim_time`` (dz-run leaves it false); the controller, the recorder and the other nodes run
with ``use_sim_time: true`` on that ``/clock``. Set on the plant too (a launch file's global
``use_sim_time``), it changes no stamp, but its executor then serves its own ``/clock`` in a
Python callback each step (about 10 us a step: :func:`dz_control.ros.probes.clock_cost_us`).
In realtime the diagnostics carry wall time (ROS time with ``use_sim_time: false``) and the
states ``k dt`` since the last reset. The timers (start-up, the lockstep timeout, the 1 Hz
diagnostics) run on the steady clock whatever ``use_sim_time`` says: on sim time a stalled loop
would stop the very timer that reports it.

Subscribes ``drive/fault`` (``std_msgs/String``): a fault latches torque off and ends the run.

Services: ``~/reset`` (``std_srvs/Trigger``: back to sample 0; every counter starts over), ``~/lock_rotor`` (``std_srvs/SetBool``).

Clock modes:

* ``realtime``: a dedicated thread ticks at ``rate_hz`` against the wall clock, streaming from
  the start (torque off until a fresh command, as a drive does). After publishing state ``k``
  it blocks in an rcl wait set for the answer, then sleeps to about 150 us before the next
  deadline and spins to it; at tick ``k + 1`` it integrates ``[t_k, t_{k+1})`` with the newest
  *fresh* command (one answering one of the last ``max_command_age`` states; any other is
  counted stale, is never applied and does not feed the watchdog) and publishes state
  ``k + 1``. Without a fresh command the drive applies 0 V, and after ``command_timeout_s``
  it goes torque-off (diagnostics ERROR). Physics time is exact (``k dt``) even when a tick is
  late. The executable places itself for the measured design (``cpu``, ``realtime_priority``,
  ``dds_priority``, ``keep_awake``; see :mod:`dz_plant.rt`). ``drive/fault``
  (``std_msgs/String``, latched) from the controller latches torque off and ends the run (exit
  4).
* ``lockstep``: state ``k`` is published, and step ``k`` is integrated only when the command
  stamped with state ``k``'s stamp arrives. Identical inputs give bit-identical runs. A state
  left unanswered for ``lockstep_timeout_s`` is an error (the node reports it and stops) rather
  than a hang. Commands for other stamps are ignored and counted.
"""
from __future__ import annotations

import sys
import threading
import time
from collections.abc import Mapping
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from dz_plant.config import build_plant, plant_defaults
from dz_plant.deadzone import DeadZone
from dz_plant.drive import CommandGate, SendTimes, TimingStats, Watchdog, Window
from dz_plant.errors import (
    EXIT_FAILED,
    EXIT_FAULT,
    EXIT_OK,
    ParameterError,
    report_error,
)
from dz_plant.limits import check_magnitudes
from dz_plant.loop_link import LoopLink
from dz_plant.record_ring import attach_ring
from dz_plant.ros.cdr import JointStateLayout
from dz_plant.ros.commander import NamedCommander, qualified_name
from dz_plant.ros.executable import handle_help, init_ros, spin_until
from dz_plant.ros.params import SchemaNode
from dz_plant.ros.plant_status import PlantStatus
from dz_plant.ros.qos import (
    COMMAND_QOS,
    FAULT_QOS,
    STATE_QOS,
    ns_to_stamp,
    stamp_to_ns,
)
from dz_plant.ros.lockstep_loop import LockstepLoop
from dz_plant.ros.realtime_loop import RealtimeLoop
from dz_plant.ros.take import create_gid_subscription
from dz_plant.rt import KeepAwake, freeze_heap, release_gil_handoff
from dz_plant.signals import as_error, defer_signals, stop_code

__all__ = ['PlantNode', 'main']


class PlantNode(LockstepLoop, RealtimeLoop, PlantStatus, SchemaNode):
    """Servo-drive plant emulator node (see the module docstring).

    Args:
        node_name: Node name (default ``plant``).
        parameter_overrides: Parameters as a mapping or rclpy ``Parameter`` list.
        **kwargs: Passed to :class:`rclpy.node.Node` (``context``, ``namespace``...).

    Raises:
        ParameterError: when a parameter is invalid; the message names it.
    """

    def __init__(self, node_name: str = 'plant',
                 parameter_overrides: Mapping[str, Any] | list[Any] | None = None,
                 **kwargs: Any) -> None:
        super().__init__(node_name, parameter_overrides=parameter_overrides, **kwargs)
        model, _, values = self.declare_selected_schema('model', 'pmsm', plant_defaults)
        self.config, self.sim = build_plant(values)
        # Load the plant kernel now (compile it, on a fresh install location), at normal
        # priority: in the first realtime tick it ran under SCHED_FIFO on the loop's CPU, and
        # an installed copy's first start timed out after 60 s. reset() re-seeds the noise and
        # clears the history, so the run is unchanged.
        self.sim.step(0.0)
        self.sim.reset()
        self.duration_s = self.config.duration_s
        self._values = values
        self.dt = self.sim.dt
        self.period_ns = round(1e9 / self.config.rate_hz)
        self.joint_names = [self.config.joint_prefix + j for j in self.sim.model.joint_names]
        self.actuated_name = self.joint_names[self.sim.model.actuated_joint]
        self.lockstep = self.config.clock_mode == 'lockstep'

        self._lock = threading.RLock()  # guards the simulator against service callbacks
        self.gate = CommandGate(self.actuated_name, self.period_ns)
        self.watchdog = Watchdog(self.config.command_timeout_s)
        self.max_command_age = int(values['max_command_age'])
        self._margin_ns = int(values['spin_margin_us'] * 1000)
        self.late_ticks = 0        # realtime ticks that started more than one period late
        self.missed_commands = 0   # realtime ticks with no fresh answer to the previous state
        self.overruns = 0          # realtime periods stepped unpublished after a stall > 20 ms
        self.error: str | None = None
        self.exit_code = EXIT_OK
        self.fault: str | None = None
        self.placement: list[str] | None = None  # None: not placed (in-process node)
        #: Called (executor thread) right after the tick thread started: the executable's
        #: placement (main()).
        self.on_tick_thread: Any = None
        self.finished: Future = Future()
        self._stats = TimingStats()
        self._window = Window()
        self._level_reason = ''
        self._publish_wall_ns = SendTimes()
        #: Called with each published state's ``(stamp ns, positions, velocities, efforts)``
        #: (fresh lists): the in-process live view's tap (``dz_control.ros.live.tap``).
        self.state_tap: Any = None
        #: Realtime: each published state's bytes also go to dz-run's recorder through this
        #: ring (``record_ring``; dz_plant/record_ring.py), instead of one more DDS delivery.
        self.record_ring = (attach_ring(values['record_ring'], 'record_ring')
                            if values['record_ring'] and not self.lockstep else None)
        #: Realtime: the private pipes to the controller (``loop_link``; dz_plant/loop_link.py):
        #: states go out and commands come in over them, and no DDS command is read.
        self.link = (LoopLink.from_parameter(str(values['loop_link']))
                     if not self.lockstep else None)
        self._voltage = 0.0
        #: On the link: the state (CDR bytes) sent to the controller and not yet published
        #: on DDS (:meth:`publish_for_others`).
        self._for_others: bytes | None = None
        self._waiting_since_ns = time.monotonic_ns()
        self._started = False
        # wait_for_reset: duration_s counts from the first ~/reset (dz-run's sample 0).
        self._epoch = not (values['wait_for_reset'] and not self.lockstep)
        self.resets = 0

        self._state_pub = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # /clock as deep as the states: one per step, and a recorder must not lose its tail.
        self._clock_pub = (self.create_publisher(Clock, '/clock', STATE_QOS) if self.lockstep
                           else None)
        # In realtime the tick thread takes the commands itself, raw, newest only, right after
        # publishing each state. The subscription then lives on a private node that no
        # executor spins: an executor would wake on every command and take the GIL from the
        # tick thread for nothing.
        self._io: Node | None = None
        self._cmd_sub: Any = None
        if self.lockstep:
            self._cmd_sub = create_gid_subscription(
                self, JointState, 'drive/command', self._on_command, STATE_QOS)
        elif self.link is None:  # on the link no DDS command is read (not even delivered)
            self._io = Node(f'{self.get_name()}_io', namespace=self.get_namespace(),
                            context=self.context, start_parameter_services=False)
            self._cmd_sub = create_gid_subscription(
                self._io, JointState, 'drive/command', lambda _data, _info: None, COMMAND_QOS)
        commander = str(values['commander'])
        self.commander: NamedCommander | None = None
        if commander and self._cmd_sub is not None:
            self.commander = NamedCommander(
                self, self._cmd_sub.topic_name, qualified_name(commander, self.get_namespace()))
            self.gate.allowed = self.commander.allows
        self._cmd_layout = JointStateLayout([self.actuated_name], 0, 0, 1)
        self._state_layout = JointStateLayout(self.joint_names, len(self.joint_names),
                                              len(self.joint_names), len(self.joint_names))
        self.create_subscription(String, 'drive/fault', self._on_fault, FAULT_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/lock_rotor', self._on_lock)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = RosClock(clock_type=ClockType.STEADY_TIME)  # see "Time" in the module docstring
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self._msg = JointState()
        self._msg.name = list(self.joint_names)

        self._thread: threading.Thread | None = None
        self._handoff_released = False
        self._running = False
        if self.lockstep:
            self._start_timer = self.create_timer(0.005, self._lockstep_start, clock=steady)
        else:
            # Start ticking from the executor, once it spins, so construction and discovery do
            # not eat into the first deadlines.
            self._start_timer = self.create_timer(0.01, self._realtime_start, clock=steady)
        self.get_logger().info(
            f'plant ready: model={model}, {self.config.rate_hz:g} Hz, {self.config.clock_mode}, '
            f'joints={self.joint_names}')

    @property
    def rejected(self) -> int:
        """Malformed commands (see :class:`~dz_plant.drive.CommandGate`)."""
        return self.gate.rejected

    @property
    def stale(self) -> int:
        """Valid commands not applied (see :class:`~dz_plant.drive.CommandGate`)."""
        return self.gate.stale

    @property
    def torque_off(self) -> bool:
        """The watchdog's verdict (realtime)."""
        return self.watchdog.torque_off

    # -- publishing -----------------------------------------------------------------------
    def _publish_state(self) -> None:
        step, position, velocity, effort = self.sim.readings()
        stamp = step * self.period_ns
        # Wall clock (CLOCK_REALTIME), the clock of rmw's received_timestamp: a command's
        # latency is its arrival at this process (stamped by the DDS receive thread) minus
        # the state's publish time.
        wall = time.time_ns() if not self.lockstep else time.monotonic_ns()
        self._publish_wall_ns.put(step, wall)
        if self._clock_pub is not None:
            clock = Clock()
            ns_to_stamp(stamp, clock.clock)
            self._clock_pub.publish(clock)
        if self.lockstep:
            msg = self._msg
            msg.position, msg.velocity, msg.effort = position, velocity, effort
            ns_to_stamp(stamp, msg.header.stamp)
            self._state_pub.publish(msg)
        else:
            # Raw CDR (dz_plant.ros.cdr): the round trip runs inside this call on the shared
            # CPU, and a message object doubled it (p50 about 131 against 65 us, measured).
            data = self._state_layout.encode(stamp, position, velocity, effort)
            if self.link is not None:
                # With a record ring: the ring before the link (a plant killed between the
                # two left a bag holding the answer to a state it did not hold: test_faults.py,
                # plant SIGKILL), the DDS publish once the answer is in (publish_for_others,
                # after the tick's wait), out of the round trip. Without one the bag is
                # recorded from DDS, whose log time is the receive time: published after the
                # answer, a state was logged after the command answering it (CI,
                # test_record_rings.py[dds]), so there it goes before the link, into the round
                # trip (p50 316 against 245 us, docs/RELIABILITY.md).
                self.publish_for_others()
                if self.record_ring is not None:
                    self.record_ring.write(data, wall)
                    self._for_others = data
                else:
                    self._state_pub.publish(data)
                self.link.send(data)
            else:
                self._state_pub.publish(data)
                if self.record_ring is not None:
                    self.record_ring.write(data, wall)   # the bag's log time: the publish time
        if self.state_tap is not None:  # the live view beside (dz_control.ros.live.tap)
            self.state_tap(stamp, position, velocity, effort)

    def published_state(self) -> tuple[int, Any, Any, Any] | None:
        """The last joint state published in lockstep, as ``(stamp ns, positions, velocities,
        efforts)`` (rad or m, rad/s or m/s, N m or N; one per joint), read from the message the
        plant reuses each step; ``None`` before the first or in realtime. For the live view's
        last frame (:meth:`dz_control.ros.live.shared.SharedTaps.flush`)."""
        msg = self._msg
        if not self.lockstep or not len(msg.position):
            return None
        return (stamp_to_ns(msg.header.stamp), list(msg.position), list(msg.velocity),
                list(msg.effort))

    def publish_for_others(self) -> None:
        """On the link with a record ring: publish the state last sent to the controller on
        DDS, if not done yet (its record-ring copy went before the link)."""
        with self._lock:
            pending, self._for_others = self._for_others, None
            if pending is not None:
                self._state_pub.publish(pending)

    def _end_step(self) -> int | None:
        """The step at which the run is done (``duration_s`` from the epoch), ``None`` when
        it runs until shut down."""
        if not (self._epoch and self.duration_s > 0.0):
            return None
        return -(-round(self.duration_s * 1e9) // self.period_ns)

    def _done(self) -> bool:
        end = self._end_step()
        return end is not None and self.sim.step_index >= end

    def _finish(self, error: str | None = None, code: int = EXIT_FAILED) -> None:
        self._running = False
        self.publish_for_others()   # on the link: the run's last state, for the bag too
        if error is not None and self.error is None:
            self.error = error
            self.exit_code = code
            self.get_logger().error(error)
        if not self.finished.done():
            # The final counters are the last word: no 1 Hz snapshot after them (a bag's last
            # plant status was a non-final one once the run had ended, in process).
            self._diag_timer.cancel()
            self._publish_diagnostics(final=True)
            self.finished.set_result(self.error is None)
            if self.executor is not None:
                self.executor.wake()   # main's turn returns now, not at the end of its wait

    # -- realtime ---------------------------------------------------------------------------
    def _commander_connected(self) -> bool:
        """Whether the commander (the named one, when ``commander`` is set) publishes
        commands and ``min_subscribers`` take the states."""
        if self.link is not None:
            return True   # dz-run made the link with the controller on its other end
        return (self._state_pub.get_subscription_count() >= self.config.min_subscribers
                and self._cmd_sub.get_publisher_count() > 0
                and (self.commander is None or bool(self.commander.refresh())))

    def _on_fault(self, msg: String) -> None:
        """The controller tripped (following error): latch torque off and end the run."""
        with self._lock:
            if self.fault is not None:
                return
            self.fault = msg.data or 'fault'
            self._voltage = 0.0
        self._finish(f'drive fault: {self.fault}; torque off', EXIT_FAULT)

    # -- services and parameters ---------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Back to sample 0 with every counter and timing figure started over, so that a run
        started by a reset (dz-run in realtime) reports its own figures, as its bag does."""
        with self._lock:
            self.sim.reset()
            self.gate = self.gate.restarted()  # counters start over; the owner stays
            self.watchdog.reset()
            self.late_ticks = self.missed_commands = self.overruns = 0
            self._stats = TimingStats()
            self._window = Window()
            self._publish_wall_ns.clear()
            self._voltage = 0.0
            self._epoch = True
            self.resets += 1
            if self._started or not self.lockstep:
                self._waiting_since_ns = time.monotonic_ns()
                self._publish_state()
        response.success = True
        response.message = 'plant reset to the initial state at t = 0'
        return response

    def _on_lock(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        with self._lock:
            self.sim.locked = bool(request.data)
        response.success = True
        response.message = 'rotor locked' if request.data else 'rotor released'
        self.get_logger().info(response.message)
        return response

    def _on_set_parameters(self, params: list[Any]) -> SetParametersResult:
        """Live changes: the dead-zone truth and the watchdog timeout; the rest is read-only."""
        changes = {p.name: p.value for p in params}
        live = {k for k in changes if k.startswith('deadzone.') or k == 'command_timeout_s'}
        if not getattr(self, 'sim', None):  # during declaration
            return SetParametersResult(successful=True)
        frozen = sorted(set(changes) - live)
        if frozen:
            return SetParametersResult(successful=False,
                                       reason=f'read-only while running: {", ".join(frozen)}')
        values = dict(self._values)
        values.update(changes)
        try:
            cfg, _ = build_plant(values)
            check_magnitudes(values, changes)  # |x| <= 1e9 and finite, as in a file
            dz = DeadZone(**{k[9:]: float(v) for k, v in values.items()
                             if k.startswith('deadzone.')})
        except (ParameterError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        with self._lock:
            self.sim.deadzone = dz
            self.config = cfg
            self.watchdog.timeout_s = cfg.command_timeout_s
            self._values = values
        return SetParametersResult(successful=True)

    def flush(self, timeout_s: float) -> None:
        """Wait until subscribers acknowledged what was published (reliable QoS), or timeout."""
        for pub in (self._state_pub, self._diag_pub):
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9)))
            except Exception:  # noqa: BLE001 - context already shut down
                pass

    def destroy_node(self) -> None:
        """Stop the realtime thread before the node's entities go away."""
        self._running = False
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        if self._thread is not None and not self._handoff_released:
            self._handoff_released = True
            release_gil_handoff()
        if self._io is not None:
            self._io.destroy_node()
        if self.record_ring is not None:
            self.record_ring.close()
        if self.link is not None:
            self.link.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Executable ``plant`` / ``dz-plant``: run the plant node until shutdown or ``duration_s``.

    In realtime it places itself for the loop (pinned CPU, ``SCHED_FIFO``, CPU kept awake;
    :mod:`dz_plant.rt`) and says in its log and diagnostics what the host refused.

    Returns:
        0 on success, 1 on a run-time error (lockstep timeout), 2 on invalid parameters,
        4 on a drive fault (``drive/fault``), 130 / 143 when SIGINT / SIGTERM stopped it.
    """
    if handle_help(args, 'dz-plant', 'plant', __doc__, plant_defaults()):
        return EXIT_OK
    try:
        init_ros(args)
        node = PlantNode()
    except (ParameterError, KeyboardInterrupt) as err:
        rclpy.try_shutdown()
        return report_error('plant', as_error(err))
    keep_awake = None
    if not node.lockstep:
        if node._values['keep_awake']:
            keep_awake = KeepAwake()
            if keep_awake.ineffective:
                node.get_logger().info(f'keep_awake: {keep_awake.ineffective}')
        again: list[Any] = []

        def place_again() -> None:
            # Twice more, 0.5 s apart: discovery of the controller creates DDS threads after
            # the first placement.
            node.place_threads(keep_awake)
            if len(again) >= 3:
                again[0].cancel()
            again.append(None)

        def on_tick_thread() -> None:
            node.place_threads(keep_awake)
            again.append(node.create_timer(0.5, place_again))

        node.on_tick_thread = on_tick_thread
        freeze_heap()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stopped = EXIT_OK
    try:
        # Turns of 1 s: the end of the run and a signal wake the executor (spin_until), and
        # the 1 Hz diagnostics timer does anyway. With 0.1 s turns each empty turn (Python
        # holding the GIL at normal priority; 560 us in the controller, session 13) made the
        # realtime tick over 100 us late ten times a second. One 30 s run each, from the bags'
        # log times (session 14): 345 bursts of ticks over 100 us late, many 100 ms apart,
        # against 154; lateness p99 109 against 61 us; the plant's jitter p99 94.5 against
        # 31.5 us.
        spin_until(executor, node.finished.done, turn_s=1.0)
    except KeyboardInterrupt as err:  # SIGINT / SIGTERM (dz_plant.signals): 130 / 143
        stopped = stop_code(err)
    except ExternalShutdownException:
        pass
    finally:
        defer_signals()  # a second signal must not cut the teardown short
        code = node.exit_code if node.error else stopped
        if not node.finished.done():
            try:
                node._finish()  # stopped from outside: the final diagnostics still go out
            except Exception:  # noqa: BLE001 - the context is already shut down (Ctrl-C)
                pass
        node.flush(timeout_s=0.5)
        node.destroy_node()
        if keep_awake is not None:
            keep_awake.close()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
