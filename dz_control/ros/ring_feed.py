"""dz-run's side of a realtime run's record rings (dz_plant/record_ring.py): it makes one ring
per hot topic, names them to the plant and the controller processes, and hands what they write
to the recorder and to the run's own analysis reader, instead of subscribing to those topics.

Why (docs/RELIABILITY.md, "Figures, session 11"): each DDS delivery to dz-run's process is made
on the loop's shared CPU by the publishing thread, three of the five deliveries of every tick.
The topics are still published as before; only dz-run stops being a DDS reader of them.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from dz_control.scenario import run_flag
from dz_plant.record_ring import RecordRing, rings_supported

__all__ = ['RING_TOPICS', 'RingFeed', 'use_rings']

#: The hot topics of a realtime run: topic -> (type, process that writes it, its parameter).
RING_TOPICS = {
    'joint_states': ('sensor_msgs/msg/JointState', 'plant', 'record_ring'),
    'drive/command': ('sensor_msgs/msg/JointState', 'controller', 'record_ring_command'),
    'controller/analysis': ('sensor_msgs/msg/JointState', 'controller',
                            'record_ring_analysis'),
}

Consumer = Callable[[int, int, bytes], None]


def use_rings(run: Mapping[str, Any]) -> bool:
    """Whether a realtime run takes its hot topics from rings: ``run.record_rings`` (default
    true; false: through DDS, as any other recorder), on a CPU that supports them.

    Raises:
        ParameterError: ``record_rings`` is not a boolean.
    """
    return run_flag(run, 'record_rings', True) and rings_supported()


class RingFeed:
    """The rings of one realtime run, owned by dz-run's process (:meth:`close` removes them).

    A consumer of a topic is called as ``consumer(sequence, time_ns, data)`` for every
    message, oldest first, from :meth:`poll` (dz-run's spinner calls it between its takes).
    """

    def __init__(self) -> None:
        self.rings = {topic: RecordRing.create() for topic in RING_TOPICS}
        self._consumers: dict[str, list[Consumer]] = {topic: [] for topic in RING_TOPICS}

    def parameters(self) -> dict[str, dict[str, str]]:
        """The ring parameters of each process: ``{'plant': {...}, 'controller': {...}}``."""
        out: dict[str, dict[str, str]] = {'plant': {}, 'controller': {}}
        for topic, (_, process, param) in RING_TOPICS.items():
            out[process][param] = self.rings[topic].name
        return out

    def feed(self, topic: str, consumer: Consumer) -> None:
        """Hand every message of ``topic`` to ``consumer`` from now on."""
        self._consumers[topic].append(consumer)

    def poll(self) -> int:
        """Hand over what the processes wrote since the last poll; returns how many."""
        n = 0
        for topic, ring in self.rings.items():
            consumers = self._consumers[topic]
            for seq, time_ns, data in ring.read():
                for consumer in consumers:
                    consumer(seq, time_ns, data)
                n += 1
        return n

    def lost(self) -> dict[str, int]:
        """Messages per topic that no consumer will get: the writer lapped the reader."""
        return {topic: ring.lost for topic, ring in self.rings.items()}

    def close(self) -> None:
        """Remove the rings. Idempotent."""
        for ring in self.rings.values():
            ring.close()
