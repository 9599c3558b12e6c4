"""The plant's realtime tick loop (a mixin of :class:`~dz_plant.ros.plant_node.PlantNode`).

The loop of the measured design (:mod:`dz_plant.rt`; figures in docs/RELIABILITY.md): after
publishing state ``k`` the tick thread blocks in an rcl wait set for the answer (on the shared
CPU it is usually queued before ``publish()`` returns, the controller and both processes' DDS
threads being above the tick thread), sleeps to ``spin_margin_us`` before the next deadline
and spins to it, applies the newest *fresh* command (:class:`~dz_plant.drive.CommandGate`) and
publishes state ``k + 1``. Commands are taken as raw CDR, newest only.
"""
from __future__ import annotations

import threading
import time
from typing import Any

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from dz_plant.errors import CommandError
from dz_plant.ros.cdr import JointStateLayout
from dz_plant.ros.qos import stamp_to_ns
from dz_plant.ros.take import take_all, wait_for_data
from dz_plant.rt import KeepAwake, apply_placement, prompt_gil_handoff, wait_until

__all__ = ['RealtimeLoop']

#: A tick this late (ns) steps the plant over the periods that passed instead of catching up.
_MAX_BEHIND_NS = 20_000_000


class RealtimeLoop:
    """The realtime half of the plant node; it uses the node's simulator, gate, watchdog,
    statistics and publishers (see :class:`~dz_plant.ros.plant_node.PlantNode`)."""

    def _realtime_start(self) -> None:
        if self.config.wait_for_commander and not self._commander_connected():
            return
        self._start_timer.cancel()
        if self._thread is None:
            self._running = True
            prompt_gil_handoff()   # released in destroy_node (plant_node.py)
            self._thread = threading.Thread(target=self._realtime_loop, name='plant-rt',
                                            daemon=True)
            self._thread.start()
            if self.on_tick_thread is not None:
                self.on_tick_thread()

    def place_threads(self, keep_awake: KeepAwake | None = None) -> list[str]:
        """Executable only: pin every thread to ``cpu`` and give the tick thread and the
        DDS threads their ``SCHED_FIFO`` priorities (see :mod:`dz_plant.rt`); the calling
        thread, the executor's, stays at normal scheduling. Called again once the controller
        matched, for the DDS threads created by discovery.

        Returns:
            What the host refused (also logged once, and shown in diagnostics).
        """
        if self._thread is None or self._thread.native_id is None:
            return []
        v = self._values
        notes = apply_placement([self._thread.native_id], int(v['realtime_priority']),
                                int(v['dds_priority']), int(v['cpu']),
                                background_tids=[threading.get_native_id()])
        if keep_awake is not None and keep_awake.refused:
            notes.append(keep_awake.refused)
        if notes and notes != self.placement:
            self.get_logger().warning('realtime placement refused, running anyway: '
                                      + '; '.join(notes))
        self.placement = notes
        return notes

    def _realtime_loop(self) -> None:
        try:
            self._realtime_ticks()
        except Exception as err:  # noqa: BLE001 - reported, never a silent thread death
            if self._running and rclpy.ok(context=self.context):
                self._finish(f'realtime loop failed: {type(err).__name__}: {err}')
            # else: the context was shut down under us (Ctrl-C before destroy_node): quiet exit

    def _realtime_ticks(self) -> None:
        period = self.period_ns
        waitset = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, self.context.handle)
        start = time.monotonic_ns()
        with self._lock:
            self._publish_state()
        k = 1
        while self._running and rclpy.ok(context=self.context):
            deadline = start + k * period
            # Block for the answer to the state just published (on a shared CPU it is usually
            # already queued when publish() returns), then sleep to just before the deadline
            # and spin to it: sleep overshoot is the latency tail (p99 70-168 us measured).
            answered = self._await_answer(waitset, deadline - self._margin_ns)
            if self.link is not None:
                self.publish_for_others()   # the answer is in (or the wait is over)
            now = time.monotonic_ns()
            # Far behind (the host stalled us for 20 ms or more): no burst of back-to-back
            # ticks to catch up. The periods that passed are stepped on with the drive's rule
            # (the motor does not wait for a stalled loop) and not published, and the schedule
            # stays on its grid. Before, the schedule was re-anchored: the plant's time slipped
            # behind the wall clock (rate 1,996.5 Hz, 0.18% slow, median of 3 30 s runs) and
            # the stall was in no figure (the jitter counted from the new anchor). Below 20 ms
            # the loop catches up: skipping every tick a period late cost on-time 0.9963-0.9976
            # against 0.9999 for no clear jitter gain (docs/RELIABILITY.md).
            skip = (now - deadline) // period if now - deadline > _MAX_BEHIND_NS else 0
            now = wait_until(deadline, self._margin_ns)
            if not answered:
                self._take_commands()  # an answer that came in while we slept and spun
            lateness = now - deadline
            with self._lock:
                # Counted under the lock: a reset served between the count and the step (the
                # executor thread runs at normal priority, preempted anywhere) counted a tick
                # on the old figures and stepped the new run: ticks 5,999 of 6,000 steps.
                self._stats.tick(now, lateness)
                if lateness > period:
                    self.late_ticks += 1
                current = self.sim.step_index
                missed = self.gate.newest_step != current
                self.missed_commands += missed
                self._window.tick(missed)
                if self.watchdog.check(now):
                    self.get_logger().warning(
                        'watchdog: no fresh command, torque off' if self.watchdog.torque_off
                        else 'watchdog: fresh commands, torque on')
                enabled = not self.watchdog.torque_off and self.fault is None
                if skip:
                    skip = self._step_unpublished(skip, enabled)
                self._step_drive(enabled)
                self._publish_state()
                done = self._done()
            if done:
                self._finish()
                break
            k += 1 + skip

    def _step_unpublished(self, periods: int, enabled: bool) -> int:
        """Step the simulator over ``periods`` sample periods that passed during a stall,
        each with the drive's rule (the newest command while fresh, else 0 V), publishing
        nothing; never past the run's last sample. Each is an overrun and a period without a
        fresh answer (missed, in the on-time ratio); the grid rate keeps them.

        Returns:
            The periods stepped.
        """
        end = self._end_step()
        if end is not None:
            periods = max(0, min(periods, end - self.sim.step_index - 1))
        for _ in range(periods):
            self._step_drive(enabled)
        self.overruns += periods
        self.missed_commands += periods
        self._stats.skip(periods)
        self._window.skip(periods)
        return periods

    def _step_drive(self, enabled: bool) -> None:
        """One sample period of the drive: the newest command while it is fresh (it answers
        one of the last ``max_command_age`` states), else 0 V."""
        fresh = self.gate.fresh(self.sim.step_index, self.max_command_age)
        self.sim.step(self._voltage if fresh else 0.0, enabled=enabled)

    def _await_answer(self, waitset: Any, until_ns: int) -> bool:
        """Take commands until the answer to the current state is in (``True``), or until
        ``until_ns`` (``False``)."""
        sub, link = self._cmd_sub, self.link
        while True:
            if self._take_commands(until_answered=True) or not self._running:
                return self._answered()
            remaining = until_ns - time.monotonic_ns()
            if remaining <= 0:
                return False
            try:
                if link is not None:
                    link.wait(remaining)
                else:
                    wait_for_data(self.context, waitset, (sub,), remaining)
            except Exception:  # noqa: BLE001 - destroyed at shutdown
                return False

    def _answered(self) -> bool:
        """Whether the newest accepted command answers the current state."""
        return self.gate.newest_step == self.sim.step_index

    def _take_commands(self, until_answered: bool = False) -> bool:
        """Take the queued commands (raw CDR, with their publisher's GID) and keep the newest
        fresh one of the drive's owner; with ``until_answered``, stop at the answer to the
        current state. That is one take a tick: on the shared CPU the answer is queued when
        publish() returns, and the empty takes that followed it (3 takes a tick, 2 empty) cost
        the tick 40-54 us of its 200 (measured 2026-12-17). Commands queued behind the answer
        (a rogue's, a duplicate) are taken at the next tick.

        Returns:
            Whether the current state is answered.
        """
        if self.link is not None:
            # The link's commands are the controller's (no other process holds the pipe):
            # no publisher to judge. Each is stamped as it is read, by this thread.
            for data in self.link.receive():
                self._on_raw_command(data, time.time_ns(), None)
            return self._answered()
        for data, info in take_all(self._cmd_sub):
            self._on_raw_command(data, info.get('received_timestamp') or time.time_ns(),
                                 info.get('publisher_gid'))
            if until_answered and self._answered():
                return True  # the rest stay queued: take_all takes one at a time
        return self._answered()

    def _parse_command(self, data: bytes) -> tuple[int, float] | None:
        """``(stamp_ns, voltage)`` of a command in raw CDR, or ``None`` (rejected, counted)."""
        gate = self.gate
        layout = self._cmd_layout
        try:
            if layout.matches(data):  # the names are the layout's: only the voltage to check
                stamp, _, _, effort = layout.read(data)
                return stamp, gate.voltage(effort)
            msg = JointStateLayout.decode(data)
            return stamp_to_ns(msg.header.stamp), gate.validate(msg.name, msg.effort)
        except CommandError as err:
            if gate.rejected <= 5 or gate.rejected % 1000 == 0:
                self.get_logger().warning(f'rejected command #{gate.rejected}: {err}')
        except Exception as err:  # noqa: BLE001 - undecodable bytes: rejected, never fatal
            gate.rejected += 1
            if gate.rejected <= 5:
                self.get_logger().warning(f'rejected undecodable command: {err}')
        return None

    def _foreign(self, publisher: bytes | None, now_ns: int) -> bool:
        """Whether another publisher owns the drive (counted; logged the first times)."""
        gate = self.gate
        unverified = gate.unverified
        if not gate.is_foreign(publisher, now_ns, self.watchdog.timeout_s):
            return False
        if gate.unverified != unverified:  # discovery has not named its node yet
            if gate.unverified == 1:
                self.get_logger().info(
                    f'command from publisher {publisher.hex()} not applied until the graph '
                    f'names its node (commander {self.commander.commander})')
            return True
        if gate.foreign <= 5 or gate.foreign % 1000 == 0:
            named = self.commander
            who = (f'the drive obeys {named.commander} (commander)'
                   if named is not None and publisher not in named.gids
                   else f'the drive is commanded by {gate.owner.hex()}')
            self.get_logger().warning(
                f'foreign command #{gate.foreign} from publisher {publisher.hex()}: not applied'
                f' ({who})')
        return True

    def _foreign_news(self) -> str | None:
        """The diagnostics' WARN message when foreign commands arrived since the last
        report, else ``None``."""
        news = self.gate.foreign - getattr(self, '_foreign_seen', 0)
        self._foreign_seen = self.gate.foreign  # a reset's new gate starts at 0: no news
        if news <= 0:
            return None
        return f'{news} foreign command(s) since the last report: another publisher commands'

    def _on_raw_command(self, data: bytes, received_ns: int,
                        publisher: bytes | None = None) -> None:
        # Foreign first, before parsing: a rogue's commands cost the shared CPU as little as
        # they can (they still cost the DDS receive and this take).
        if publisher is not None and publisher != self.gate.owner:
            with self._lock:
                if self._foreign(publisher, time.monotonic_ns()):
                    return
        parsed = self._parse_command(data)
        if parsed is None:
            return
        stamp, v = parsed
        gate = self.gate
        step = gate.step_of(stamp)
        if step is None:
            return
        with self._lock:
            now = time.monotonic_ns()
            if not gate.realtime_accepts(step, self.sim.step_index, self.max_command_age):
                return
            gate.claim(publisher, now)
            sent = self._publish_wall_ns.get(step)
            if sent is not None:
                self._stats.latency.add(received_ns - sent)
                self._window.latency.add(received_ns - sent)
            self._voltage = v
            self.watchdog.feed(now)
