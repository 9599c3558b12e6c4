"""The plant node's status: its figures, counters and diagnostics (a mixin of
:class:`~dz_plant.ros.plant_node.PlantNode`, which owns the simulator, gate, watchdog and
statistics these read).

Diagnostics levels (README, "Diagnostics"): ERROR on a run-time error, a drive fault or torque
off; WARN on foreign commands, an on-time ratio below 0.95 or a latency p99 above one period over
the last second, or a refused realtime placement; OK otherwise. Values are numbers as text, and a
figure not measured yet is absent rather than "nan". The header stamp is sim time in lockstep
(the plant's own, as it publishes ``/clock``) and wall time in realtime.
"""
from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from dz_plant.drive import Window
from dz_plant.ros.qos import ns_to_stamp

__all__ = ['PlantStatus']


class PlantStatus:
    """Figures and diagnostics of the plant node (see the module docstring)."""

    def _level(self, window: tuple[float | None, float | None]) -> tuple[int, str]:
        """The diagnostics level by the documented rules (README, "Diagnostics")."""
        on_time, p99 = window
        if self.error is not None:
            return DiagnosticStatus.ERROR, self.error
        if not self.lockstep and self.watchdog.torque_off and self._stats.ticks:
            return DiagnosticStatus.ERROR, 'torque off: no fresh command'
        if (foreign := self._foreign_news()) is not None:
            return DiagnosticStatus.WARN, foreign
        if on_time is not None and on_time < Window.MIN_ON_TIME:
            return DiagnosticStatus.WARN, (f'on-time ratio {on_time:.3f} < '
                                           f'{Window.MIN_ON_TIME} over the last second')
        if p99 is not None and p99 > self.period_ns / 1e3:
            return DiagnosticStatus.WARN, (f'command latency p99 {p99:.0f} us > one period '
                                           'over the last second')
        if self.placement:
            return DiagnosticStatus.WARN, 'realtime placement refused: ' + '; '.join(
                self.placement)
        return DiagnosticStatus.OK, 'running'

    def figures(self) -> dict[str, Any]:
        """The run's figures since the start or the last reset (numbers, ``None`` = none yet).

        ``on_time_ratio``: ticks with a fresh answer to the previous state / ticks;
        ``latency_*``: state publish to the fresh answer taken (us); ``jitter_*``: tick
        lateness (us); ``latency_capped``: p99 at the histogram's 100 ms cap.
        """
        stats = self._stats
        jit = stats.jitter.summary_us()
        lat = stats.latency.summary_us()

        def num(x: float) -> float | None:
            return None if math.isnan(x) else round(x, 3)

        # The counters under the loop's lock, as the tick counts them: read bare, a tick ran
        # between the reads (the GIL switch interval is 20 us while the loop runs) and the
        # figures said 3,721 missed of 3,719 ticks (test_realtime_loop.py, stale commands).
        with self._lock:
            ticks = stats.ticks
            counts = {
                'step': self.sim.step_index, 'sim_time_s': round(self.sim.t, 6), 'ticks': ticks,
                'on_time_ratio': (1.0 - self.missed_commands / ticks) if ticks else None,
                'late_ticks': self.late_ticks, 'missed_commands': self.missed_commands,
                'rejected_commands': self.gate.rejected, 'stale_commands': self.gate.stale,
                'foreign_commands': self.gate.foreign,
                'unverified_commands': self.gate.unverified,
                'overruns': self.overruns, 'torque_off_events': self.watchdog.events,
                'watchdog': 'torque_off' if self.watchdog.torque_off else 'ok',
                'fault': self.fault, 'rotor_locked': self.sim.locked, 'resets': self.resets,
            }
        return {
            'clock_mode': self.config.clock_mode, 'step': counts['step'],
            'sim_time_s': counts['sim_time_s'], 'rate_hz': num(stats.rate_hz()),
            'ticks': ticks, 'on_time_ratio': counts['on_time_ratio'],
            'jitter_p50_us': num(jit[0]), 'jitter_p99_us': num(jit[1]),
            'jitter_max_us': num(jit[2]), 'latency_p50_us': num(lat[0]),
            'latency_p99_us': num(lat[1]),
            'latency_capped': stats.latency.capped(lat[1]),
            **{k: counts[k] for k in ('late_ticks', 'missed_commands', 'rejected_commands',
                                      'stale_commands', 'foreign_commands',
                                      'unverified_commands')},
            'commander': None if self.commander is None else self.commander.commander,
            'command_owner': None if self.gate.owner is None else self.gate.owner.hex(),
            **{k: counts[k] for k in ('overruns', 'torque_off_events', 'watchdog', 'fault',
                                      'rotor_locked', 'resets')},
            'placement': None if self.placement is None else ('; '.join(self.placement) or 'ok'),
            # How states and commands go to and from the controller (dz_plant/loop_link.py).
            'transport': 'link' if self.link is not None else 'dds',
        }

    def _publish_diagnostics(self, final: bool = False) -> None:
        window: tuple[float | None, float | None] = (None, None)
        if not final:
            fresh = Window()   # made outside the lock, swapped in under it (Window's docstring)
            with self._lock:   # the tick updates the window under it
                last, self._window = self._window, fresh
            window = last.figures()
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: servo drive'
        status.hardware_id = f'{self.get_namespace().rstrip("/")}/{self.get_name()}:{self.sim.model.name}'
        status.level, status.message = self._level(window)
        values = self.figures()
        values['window_on_time_ratio'], values['window_latency_p99_us'] = window
        values['final'] = final
        # Numbers as numbers, and an absent key rather than "nan" or "None".
        status.values = [KeyValue(key=k, value=str(v).lower() if isinstance(v, bool) else str(v))
                         for k, v in values.items() if v is not None]
        msg = DiagnosticArray()
        if self.lockstep:
            # The plant is the clock source: its sim time, the stamp of the newest state and
            # /clock (the node's own ROS clock is not on sim time; plant_node, "Time").
            ns_to_stamp(self.sim.step_index * self.period_ns, msg.header.stamp)
        else:
            msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)

    def counters(self) -> dict[str, int]:
        """Counts for summaries: rejected, stale (wrong step), late ticks, missed commands."""
        with self._lock:
            return {'rejected': self.gate.rejected, 'stale': self.gate.stale,
                    'late': self.late_ticks, 'foreign': self.gate.foreign,
                    'missed': self.missed_commands, 'overruns': self.overruns}
