"""The controller node's status: its counters and diagnostics (a mixin of
:class:`~dz_control.ros.controller_node.ControllerNode`, which owns the law, the counters and
the publishers these read).

Diagnostics levels: ERROR on a following-error fault; WARN when the plant fell silent for
``command_timeout_s``, on states of a second ``joint_states`` publisher, on rejected states,
on a non-finite output that reset the controller's state, or on a refused realtime placement;
OK otherwise. Values are numbers as text, and NaN is left out. Published at 1 Hz by the
watchdog (a steady-clock timer, which the realtime spinner calls itself:
:mod:`dz_control.ros.spinner`), once more at a fault, and a final time with the whole run's
counters.
"""
from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

__all__ = ['ControllerStatus']


class ControllerStatus:
    """Counters and diagnostics of the controller node (see the module docstring)."""

    def _watchdog(self) -> None:
        """The 1 Hz check: say once when the plant fell silent, then publish diagnostics."""
        silent = time.monotonic() - self._last_wall > self.command_timeout_s
        if silent != self._plant_silent:
            self._plant_silent = silent
            if silent and self.answered:
                self.get_logger().warning(
                    f'no joint state for {self.command_timeout_s} s: not commanding')
        self.publish_diagnostics()

    def figures(self) -> dict[str, Any]:
        """Counters for summaries and diagnostics (numbers)."""
        return {'answered': self.answered, 'duplicate_states': self.duplicates,
                'resets': self.resets, 'skipped_states': self.skipped_states,
                'rejected_states': self.rejected_states, 'internal_resets': self.internal_resets,
                'foreign_states': self.foreign_states}

    def publish_diagnostics(self, final: bool = False) -> None:
        """The controller's status: ERROR on a fault, WARN when the plant fell silent or the
        host refused the realtime placement, else OK. Once the final one (the whole run's
        counters) is out, the periodic ones stop: the final word stays the last."""
        if self._final_sent and not final:
            return
        self._final_sent = self._final_sent or final
        silent = self._plant_silent and self.answered
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: controller'
        status.hardware_id = f'{self.get_namespace().rstrip("/")}/{self.get_name()}'
        if self.fault is not None:
            status.level, status.message = DiagnosticStatus.ERROR, f'fault: {self.fault}'
        elif silent:
            status.level, status.message = DiagnosticStatus.WARN, 'plant silent'
        elif self.foreign_states > self._foreign_seen:
            status.level = DiagnosticStatus.WARN
            status.message = (f'{self.foreign_states - self._foreign_seen} state(s) of another '
                              'joint_states publisher: a second plant on the domain')
        elif self.rejected_states > self._rejected_seen:
            status.level = DiagnosticStatus.WARN
            status.message = f'{self.rejected_states - self._rejected_seen} bad state(s) rejected'
        elif self.internal_resets > self._resets_seen:
            status.level = DiagnosticStatus.WARN
            status.message = 'non-finite control output: controller state reset'
        elif self.placement:
            status.level = DiagnosticStatus.WARN
            status.message = 'realtime placement refused: ' + '; '.join(self.placement)
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        values: dict[str, Any] = {**self.figures(), **self.law.signals(), 'final': final}
        if self.placement is not None:
            values['placement'] = '; '.join(self.placement) or 'ok'
        status.values = [KeyValue(key=k, value=str(v).lower() if isinstance(v, bool) else str(v))
                         for k, v in values.items()
                         if v is not None and not (isinstance(v, float) and math.isnan(v))]
        self._rejected_seen, self._resets_seen = self.rejected_states, self.internal_resets
        self._foreign_seen = self.foreign_states
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [status]
        self._diag_pub.publish(msg)
