"""The plant node: a sampled servo drive with a dead-zone, publishing emulated sensors.

Topics (relative names, so namespaces and remapping work):

* publishes ``joint_states`` (``sensor_msgs/JointState``): stamp = sample time ``k dt``, joint
  names, quantized positions, differenced velocities, torque sensor effort;
* subscribes ``drive/command`` (``sensor_msgs/JointState``): ``name = [actuated joint]``,
  ``effort = [amplifier input voltage (V)]``, ``header.stamp`` = the stamp of the state it answers;
* publishes ``diagnostics`` (about 1 Hz) and, in lockstep, ``/clock``.

Services: ``~/reset`` (``std_srvs/Trigger``), ``~/lock_rotor`` (``std_srvs/SetBool``).

Clock modes:

* ``realtime``: a dedicated thread ticks at ``rate_hz`` against the wall clock. At tick ``k + 1``
  it integrates ``[t_k, t_{k+1})`` with the newest valid command (the answer to state ``k`` when it
  arrived in time) and publishes state ``k + 1``. Physics time is exact (``k dt``) even when a
  tick is late; late ticks are counted. Without a valid command for ``command_timeout_s`` the
  drive goes torque-off and says so in diagnostics; it resumes when commands return.
* ``lockstep``: state ``k`` is published, and step ``k`` is integrated only when the command
  stamped with state ``k``'s stamp arrives. Identical inputs give bit-identical runs. A state
  left unanswered for ``lockstep_timeout_s`` is an error (the node reports it and stops) rather
  than a hang. Commands for other stamps are ignored and counted.
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Mapping
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from dz_plant.config import build_plant, plant_defaults
from dz_plant.deadzone import DeadZone
from dz_plant.drive import CommandGate, TimingStats, Watchdog
from dz_plant.errors import CommandError, ParameterError, report_error
from dz_plant.rt import set_realtime_priority
from dz_plant.ros.params import SchemaNode
from dz_plant.ros.qos import STATE_QOS, ns_to_stamp, stamp_to_ns
from dz_plant.ros.take import take_all

__all__ = ['PlantNode', 'main']

#: Sleep until this long before a realtime deadline, then yield until it (ns).
_SLEEP_MARGIN_NS = 150_000
#: Re-anchor the realtime schedule when a tick is this late (ns), rather than catching up.
_MAX_BEHIND_NS = 20_000_000

class PlantNode(SchemaNode):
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
        self.late_ticks = 0        # realtime ticks that started more than one period late
        self.missed_commands = 0   # realtime ticks with no fresh answer to the previous state
        self.overruns = 0          # realtime schedule re-anchored after a stall > 20 ms
        self.error: str | None = None
        self.finished: Future = Future()
        self._stats = TimingStats()
        self._publish_wall_ns: dict[int, int] = {}
        self._voltage = 0.0
        self._waiting_since_ns = time.monotonic_ns()
        self._started = False

        self._state_pub = self.create_publisher(JointState, 'joint_states', STATE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        # /clock as deep as the states: one per step, and a recorder must not lose its tail.
        self._clock_pub = (self.create_publisher(Clock, '/clock', STATE_QOS) if self.lockstep
                           else None)
        # In realtime the tick thread takes the commands itself, right before each step. The
        # subscription then lives on a private node that no executor spins: an executor would
        # wake on every command and take the GIL from the tick thread for nothing.
        self._io: Node | None = None
        if self.config.clock_mode == 'realtime':
            self._io = Node(f'{self.get_name()}_io', namespace=self.get_namespace(),
                            context=self.context, start_parameter_services=False)
        self._cmd_sub = (self._io or self).create_subscription(
            JointState, 'drive/command', self._on_command, STATE_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/lock_rotor', self._on_lock)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.create_timer(1.0, self._publish_diagnostics)
        self._msg = JointState()
        self._msg.name = list(self.joint_names)

        self._thread: threading.Thread | None = None
        self._running = False
        if self.lockstep:
            self._start_timer = self.create_timer(0.005, self._lockstep_start)
        else:
            # Start ticking from the executor, once it spins, so construction and discovery do
            # not eat into the first deadlines.
            self._start_timer = self.create_timer(0.01, self._realtime_start)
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
        msg = self._msg
        step, msg.position, msg.velocity, msg.effort = self.sim.readings()
        ns_to_stamp(step * self.period_ns, msg.header.stamp)
        self._publish_wall_ns[step] = time.monotonic_ns()
        if len(self._publish_wall_ns) > 4096:
            for k in sorted(self._publish_wall_ns)[:2048]:
                del self._publish_wall_ns[k]
        if self._clock_pub is not None:
            clock = Clock()
            ns_to_stamp(step * self.period_ns, clock.clock)
            self._clock_pub.publish(clock)
        self._state_pub.publish(msg)

    def _done(self) -> bool:
        return self.duration_s > 0.0 and self.sim.step_index * self.period_ns >= round(
            self.duration_s * 1e9)

    def _finish(self, error: str | None = None) -> None:
        self._running = False
        if error is not None and self.error is None:
            self.error = error
            self.get_logger().error(error)
        if not self.finished.done():
            self._publish_diagnostics(final=True)
            self.finished.set_result(self.error is None)

    # -- commands -------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        now = time.monotonic_ns()
        gate = self.gate
        try:
            v = gate.validate(msg.name, msg.effort)
        except CommandError as err:
            if gate.rejected <= 5 or gate.rejected % 1000 == 0:
                self.get_logger().warning(f'rejected command #{gate.rejected}: {err}')
            return
        step = gate.step_of(stamp_to_ns(msg.header.stamp))
        if step is None:
            return
        sent = self._publish_wall_ns.get(step)
        if sent is not None:
            self._stats.latency.add(now - sent)
        if self.lockstep:
            with self._lock:
                if self._done() or self.error is not None:
                    return  # the run is over: the answer to the final state is not applied
                if not self._started:
                    gate.stale += 1
                    return
                if not gate.lockstep_accepts(step, self.sim.step_index):
                    return
                self.sim.step(v)
                self._waiting_since_ns = time.monotonic_ns()
                self._publish_state()
                if self._done():
                    self._finish()
            return
        with self._lock:
            if gate.realtime_accepts(step, self.sim.step_index):
                self._voltage = v
                self.watchdog.feed(now)

    # -- lockstep ---------------------------------------------------------------------------
    def _lockstep_start(self) -> None:
        """Publish state 0 once a commander is connected; then watch for unanswered states."""
        if self.error is not None or self.finished.done():
            return
        if not self._started:
            if not self._commander_connected():
                return
            with self._lock:
                self._started = True
                self._waiting_since_ns = time.monotonic_ns()
                self._publish_state()
            return
        timeout = self.config.lockstep_timeout_s
        waited = (time.monotonic_ns() - self._waiting_since_ns) / 1e9
        if timeout > 0.0 and waited > timeout:
            self._finish(f'lockstep: no command answered state {self.sim.step_index} '
                         f'(t = {self.sim.t:.4f} s) within lockstep_timeout_s = {timeout} s')

    # -- realtime ---------------------------------------------------------------------------
    def _commander_connected(self) -> bool:
        return (self._state_pub.get_subscription_count() >= self.config.min_subscribers
                and self._cmd_sub.get_publisher_count() > 0)

    def _realtime_start(self) -> None:
        if self.config.wait_for_commander and not self._commander_connected():
            return
        self._start_timer.cancel()
        if self._thread is None:
            self._running = True
            self._thread = threading.Thread(target=self._realtime_loop, name='plant-rt',
                                            daemon=True)
            self._thread.start()

    def _realtime_loop(self) -> None:
        try:
            self._realtime_ticks()
        except Exception as err:  # noqa: BLE001 - reported, never a silent thread death
            if self._running and rclpy.ok(context=self.context):
                self._finish(f'realtime loop failed: {type(err).__name__}: {err}')
            # else: the context was shut down under us (Ctrl-C before destroy_node): quiet exit

    def _realtime_ticks(self) -> None:
        period = self.period_ns
        start = time.monotonic_ns()
        with self._lock:
            self._publish_state()
        k = 1
        while self._running and rclpy.ok(context=self.context):
            deadline = start + k * period
            behind = time.monotonic_ns() - deadline
            if behind > _MAX_BEHIND_NS:
                # Far behind (the host stalled us): re-anchor the wall schedule instead of
                # running a burst of back-to-back ticks. Sim time stays exactly k dt.
                self.overruns += 1
                start += behind
                deadline += behind
            # Sleep (releasing the GIL, so the executor thread can take commands) until just
            # before the deadline, then yield in short slices: a pure busy-wait would hold the
            # GIL for the interpreter's 5 ms switch interval and starve every other thread.
            now = time.monotonic_ns()
            if deadline - now > _SLEEP_MARGIN_NS:
                time.sleep((deadline - now - _SLEEP_MARGIN_NS) / 1e9)
            while (now := time.monotonic_ns()) < deadline:
                time.sleep(0)
            self._take_pending_commands()
            lateness = now - deadline
            self._stats.tick(now, lateness)
            if lateness > period:
                self.late_ticks += 1
            with self._lock:
                if self.gate.newest_step != self.sim.step_index:
                    self.missed_commands += 1
                if self.watchdog.check(now):
                    self.get_logger().warning(
                        'watchdog: no valid command, torque off' if self.watchdog.torque_off
                        else 'watchdog: commands resumed, torque on')
                self.sim.step(self._voltage, enabled=not self.watchdog.torque_off)
                self._publish_state()
                done = self._done()
            if done:
                self._finish()
                break
            k += 1

    def _take_pending_commands(self) -> None:
        """Take queued commands directly, without waiting for the executor to dispatch them.

        The executor may take the same subscription concurrently; both paths end in
        :meth:`_on_command` under the lock, and rcl hands each message to exactly one taker.
        """
        for msg, _ in take_all(self._cmd_sub):
            self._on_command(msg)

    # -- services and parameters ---------------------------------------------------------------
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self.sim.reset()
            self.gate.reset()
            self._voltage = 0.0
            if self.lockstep and self._started:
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

    def _publish_diagnostics(self, final: bool = False) -> None:
        stats = self._stats
        jit = stats.jitter.summary_us()
        lat = stats.latency.summary_us()
        rate = stats.rate_hz()
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: servo drive'
        status.hardware_id = self.sim.model.name
        if self.error is not None:
            status.level, status.message = DiagnosticStatus.ERROR, self.error
        elif self.watchdog.torque_off:
            status.level, status.message = DiagnosticStatus.WARN, 'torque off: command timeout'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        values = {
            'clock_mode': self.config.clock_mode, 'step': self.sim.step_index,
            'sim_time_s': f'{self.sim.t:.6f}', 'rate_hz': f'{rate:.2f}', 'ticks': stats.ticks,
            'jitter_p50_us': f'{jit[0]:.1f}', 'jitter_p99_us': f'{jit[1]:.1f}',
            'jitter_max_us': f'{jit[2]:.1f}', 'latency_p50_us': f'{lat[0]:.1f}',
            'latency_p99_us': f'{lat[1]:.1f}', 'late_ticks': self.late_ticks,
            'missed_commands': self.missed_commands, 'rejected_commands': self.gate.rejected,
            'stale_commands': self.gate.stale, 'overruns': self.overruns,
            'watchdog': 'torque_off' if self.watchdog.torque_off else 'ok',
            'rotor_locked': self.sim.locked, 'final': final,
        }
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    def counters(self) -> dict[str, int]:
        """Counts for summaries: rejected, stale (wrong step), late ticks, missed commands."""
        return {'rejected': self.gate.rejected, 'stale': self.gate.stale, 'late': self.late_ticks,
                'missed': self.missed_commands, 'overruns': self.overruns}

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
        if self._io is not None:
            self._io.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Executable ``plant`` / ``dz-plant``: run the plant node until shutdown or ``duration_s``.

    Returns:
        0 on success, 1 on a run-time error (lockstep timeout), 2 on invalid parameters.
    """
    rclpy.init(args=args)
    try:
        node = PlantNode()
    except ParameterError as err:
        rclpy.try_shutdown()
        return report_error('plant', err)
    if node.config.clock_mode == 'realtime' and node.config.realtime_priority > 0:
        why = set_realtime_priority(node.config.realtime_priority)
        node.get_logger().info(why or f'SCHED_FIFO priority {node.config.realtime_priority}')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin_until_future_complete(node.finished)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # The run is over: a Ctrl-C or SIGINT from a supervisor during the teardown must not
        # kill the process half way (it exited -2 instead of 0 when stopped right after
        # finishing).
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        error = node.error
        node.flush(timeout_s=0.5)
        node.destroy_node()
        rclpy.try_shutdown()
    return 1 if error else 0


if __name__ == '__main__':
    sys.exit(main())
