"""The plant's lockstep loop (a mixin of :class:`~dz_plant.ros.plant_node.PlantNode`).

State ``k`` is published, and step ``k`` is integrated only when the command stamped with
state ``k``'s stamp arrives from the drive's owner; identical inputs give bit-identical runs.
A state left unanswered for ``lockstep_timeout_s`` ends the run with an error rather than a
hang. The realtime half is :mod:`dz_plant.ros.realtime_loop`.
"""
from __future__ import annotations

import time
from typing import Any

__all__ = ['LockstepLoop']


class LockstepLoop:
    """The lockstep half of the plant node; it uses the node's simulator, gate, statistics and
    publishers (see :class:`~dz_plant.ros.plant_node.PlantNode`)."""

    def _on_command(self, data: bytes, info: dict[str, Any]) -> None:
        """Lockstep: apply the owner's answer to the current state and publish the next one
        (raw CDR with the publisher's GID: :func:`~dz_plant.ros.take.create_gid_subscription`)."""
        now = time.monotonic_ns()
        parsed = self._parse_command(data)
        if parsed is None:
            return
        gate = self.gate
        step = gate.step_of(parsed[0])
        if step is None:
            return
        publisher = info.get('publisher_gid')
        if self.lockstep:
            with self._lock:
                if self._done() or self.error is not None:
                    return  # the run is over: the answer to the final state is not applied
                if not self._started:
                    gate.stale += 1
                    return
                if self._foreign(publisher, now):
                    return
                sent = self._publish_wall_ns.get(step)
                if sent is not None:
                    self._stats.latency.add(now - sent)
                if not gate.lockstep_accepts(step, self.sim.step_index):
                    return
                gate.claim(publisher, now)
                self.sim.step(parsed[1])
                self._waiting_since_ns = time.monotonic_ns()
                self._publish_state()
                if self._done():
                    self._finish()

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
