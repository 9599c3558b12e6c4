"""The drive's named commander: which ``drive/command`` publishers may own the drive.

A drive obeys the controller it is configured for, not whoever answers first. With the plant's
``commander`` parameter set (a node name: ``controller``, relative to the plant's namespace, or
``/axis1/controller``), the plant looks the name up in the ROS graph
(``Node.get_publishers_info_by_topic``, which gives each publisher's node and GID) and only
those GIDs may own the drive (:attr:`dz_plant.drive.CommandGate.allowed`). A command of any
other publisher is foreign from the first one on: a rogue already answering when the plant
starts can no longer win the drive's first command (measured before: it won 3 of 4 times and
drove the motor to 250 rad). ``''`` keeps first come, first owner.

The graph is asked when a command of a GID it has not placed yet arrives (the controller's first
commands can come before discovery names its node; a restarted controller has a new GID), at
most every :data:`REFRESH_S`; a GID the graph gives to another node is judged without asking
again, so a rogue sending at 2 kHz costs no query per command.

This is ownership, not security: a node name is not a credential (docs/RELIABILITY.md,
"Command ownership").
"""
from __future__ import annotations

import time
from typing import Any

from dz_plant.ros.take import GID_SIZE

__all__ = ['REFRESH_S', 'UNKNOWN_NODE', 'NamedCommander', 'qualified_name']

#: The graph's node name for an endpoint whose participant has not told its nodes yet.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Least time between two graph queries for unknown publishers (s).
REFRESH_S = 0.02


def qualified_name(name: str, namespace: str) -> str:
    """``name`` as a fully-qualified node name: absolute as given, else under ``namespace``
    (``controller`` in ``/axis1`` is ``/axis1/controller``)."""
    if name.startswith('/'):
        return name
    ns = namespace.rstrip('/')
    return f'{ns}/{name}' if ns else f'/{name}'


class NamedCommander:
    """The GIDs of the commander node's publishers on one topic.

    Args:
        node: The node whose graph view is asked (``get_publishers_info_by_topic``).
        topic: The resolved command topic (``/drive/command``).
        commander: The commander's fully-qualified node name.

    Attributes:
        gids: The commander's publisher GIDs found so far (16 bytes each).
        others: GIDs the graph gives to other nodes.
    """

    def __init__(self, node: Any, topic: str, commander: str) -> None:
        self._node = node
        self.topic = topic
        self.commander = commander
        self.gids: frozenset[bytes] = frozenset()
        self.others: set[bytes] = set()
        self._asked_ns = 0

    def allows(self, gid: bytes) -> bool | None:
        """Whether ``gid`` is one of the commander's publishers (the graph asked when it has
        not placed ``gid`` yet); ``None`` while the graph does not name its node."""
        if gid in self.gids:
            return True
        if gid in self.others:
            return False
        self.refresh()
        return True if gid in self.gids else False if gid in self.others else None

    def refresh(self) -> frozenset[bytes]:
        """Ask the graph again (unless it was asked less than :data:`REFRESH_S` ago); the GIDs
        found are added, none is removed (a publisher gone from the graph sends nothing more
        anyway).

        Returns:
            :attr:`gids`.
        """
        now = time.monotonic_ns()
        if now - self._asked_ns < REFRESH_S * 1e9:
            return self.gids
        self._asked_ns = now
        try:
            infos = self._node.get_publishers_info_by_topic(self.topic)
        except Exception:  # noqa: BLE001 - a node being destroyed: keep what is known
            return self.gids
        for info in infos:
            gid = bytes(info.endpoint_gid[:GID_SIZE])
            if info.node_name == UNKNOWN_NODE:
                # Matched, but the node's name has not been discovered yet (it comes on
                # another topic, ros_discovery_info): measured, the controller's first commands
                # arrived while the graph still said this. Not placed: asked again.
                continue
            if qualified_name(info.node_name, info.node_namespace) == self.commander:
                if gid not in self.gids:
                    self.gids = self.gids | {gid}
            else:
                self.others.add(gid)
        return self.gids
