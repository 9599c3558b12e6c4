"""Command ownership (issue 14): the drive obeys one commander at a time
(dz_plant.drive.CommandGate.is_foreign / claim), without ROS."""
from __future__ import annotations

import pytest

from dz_plant.drive import CommandGate

A, B, C = b'A' * 16, b'B' * 16, b'C' * 16
MS = 1_000_000
TIMEOUT_S = 0.05


def apply(gate: CommandGate, publisher: bytes | None, now_ns: int, step: int,
          current: int) -> bool:
    """The plant's order (realtime): foreign first, then freshness, then the claim."""
    if gate.is_foreign(publisher, now_ns, TIMEOUT_S):
        return False
    if not gate.realtime_accepts(step, current, max_age=4):
        return False
    gate.claim(publisher, now_ns)
    return True


def test_first_valid_fresh_command_takes_the_drive() -> None:
    gate = CommandGate('motor', 500_000)
    assert gate.owner is None
    assert apply(gate, A, 0, 0, 0)
    assert gate.owner == A and gate.owners == 1
    assert apply(gate, A, 1 * MS, 1, 1)
    assert gate.foreign == 0


def test_a_stale_command_does_not_take_the_drive() -> None:
    gate = CommandGate('motor', 500_000)
    assert not apply(gate, B, 0, 7, 3)  # answers a state not yet published: stale
    assert gate.owner is None and gate.stale == 1 and gate.foreign == 0
    assert apply(gate, A, 0, 3, 3)
    assert gate.owner == A


def test_foreign_commands_are_counted_and_never_applied() -> None:
    gate = CommandGate('motor', 500_000)
    assert apply(gate, A, 0, 0, 0)
    for k in range(1, 101):
        # The rogue answers first, with the right stamp: dropped, counted, and it does not
        # consume the step (the owner's answer to the same state is still applied).
        assert not apply(gate, B, k * MS // 2, k, k)
        assert apply(gate, A, k * MS // 2, k, k)
    assert gate.foreign == 100 and gate.stale == 0 and gate.owner == A
    assert gate.newest_step == 100


@pytest.mark.parametrize('lockstep', [False, True])
def test_release_after_timeout_then_a_new_owner(lockstep: bool) -> None:
    gate = CommandGate('motor', 500_000)

    def try_apply(pub: bytes, now: int, step: int) -> bool:
        if gate.is_foreign(pub, now, TIMEOUT_S):
            return False
        ok = (gate.lockstep_accepts(step, step) if lockstep
              else gate.realtime_accepts(step, step, 4))
        if ok:
            gate.claim(pub, now)
        return ok

    assert try_apply(A, 0, 0)
    assert not try_apply(B, 50 * MS, 1)           # exactly at the timeout: still A's
    assert gate.foreign == 1
    assert try_apply(B, 50 * MS + 1, 2)           # A silent for more than 50 ms: released
    assert gate.owner == B and gate.owners == 2
    assert not try_apply(A, 60 * MS, 3)           # the old owner is foreign now
    assert gate.foreign == 2
    assert try_apply(B, 61 * MS, 4)


def test_owner_silence_counts_from_its_last_applied_command() -> None:
    gate = CommandGate('motor', 500_000)
    for k in range(10):
        assert apply(gate, A, k * 40 * MS, k, k)  # every 40 ms: never silent for 50 ms
        assert not apply(gate, B, k * 40 * MS + 1, k, k)
    assert gate.owner == A and gate.foreign == 10


def test_commands_without_a_publisher_gid_are_not_judged() -> None:
    gate = CommandGate('motor', 500_000)
    assert apply(gate, None, 0, 0, 0)
    assert gate.owner is None and gate.owners == 0
    assert apply(gate, A, 1, 1, 1)
    assert apply(gate, None, 2, 2, 2)  # unknown: neither foreign nor owner
    assert gate.owner == A and gate.foreign == 0


def test_foreign_is_not_rejected_or_stale() -> None:
    gate = CommandGate('motor', 500_000)
    assert apply(gate, A, 0, 0, 0)
    assert not apply(gate, B, 1, 1, 1)
    assert (gate.rejected, gate.stale, gate.foreign) == (0, 0, 1)


def test_a_reset_keeps_the_owner_and_starts_the_counters_over() -> None:
    gate = CommandGate('motor', 500_000)
    assert apply(gate, A, 0, 0, 0)
    assert not apply(gate, B, 1, 1, 1)
    gate = gate.restarted()  # plant/reset: sample 0 again
    assert (gate.foreign, gate.stale, gate.rejected, gate.newest_step) == (0, 0, 0, -1)
    assert gate.owner == A
    assert not apply(gate, B, 2, 0, 0)   # the rogue answers the new state 0 first: foreign
    assert apply(gate, A, 3, 0, 0)
    assert CommandGate('motor', 500_000).restarted().owner is None


# -- the named commander (dz_plant/ros/commander.py) ----------------------------------------
class _Info:
    def __init__(self, node: str, ns: str, gid: bytes) -> None:
        self.node_name, self.node_namespace = node, ns
        self.endpoint_gid = list(gid) + [0] * 8  # rclpy may report more than the 16 bytes


class _Graph:
    """A node's graph view: what get_publishers_info_by_topic answers, and how often."""

    def __init__(self, infos: list[_Info]) -> None:
        self.infos = infos
        self.asked = 0

    def get_publishers_info_by_topic(self, topic: str) -> list[_Info]:
        assert topic == '/axis1/drive/command'
        self.asked += 1
        return list(self.infos)


CTRL, ROGUE = b'C' * 16, b'R' * 16


def test_qualified_names() -> None:
    from dz_plant.ros.commander import qualified_name
    assert qualified_name('controller', '/') == '/controller'
    assert qualified_name('controller', '/axis1') == '/axis1/controller'
    assert qualified_name('/other/ctl', '/axis1') == '/other/ctl'


def test_only_the_named_nodes_publishers_own_the_drive() -> None:
    from dz_plant.ros.commander import NamedCommander
    graph = _Graph([_Info('rogue', '/axis1', ROGUE), _Info('controller', '/axis1', CTRL)])
    named = NamedCommander(graph, '/axis1/drive/command', '/axis1/controller')
    gate = CommandGate('motor', 500_000)
    gate.allowed = named.allows
    # The rogue comes first: foreign, and the drive stays free for the controller.
    assert gate.is_foreign(ROGUE, 0, 0.05) and gate.owner is None
    gate.claim(CTRL, 0)
    assert not gate.is_foreign(CTRL, 1, 0.05)
    # Long after the controller went silent the rogue is still foreign (no release to it).
    assert gate.is_foreign(ROGUE, 10**12, 0.05)
    assert (gate.foreign, gate.unverified) == (2, 0)
    # A GID the graph gives to another node is judged without asking again.
    asked = graph.asked
    for _ in range(100):
        assert gate.is_foreign(ROGUE, 10**12, 0.05)
    assert graph.asked == asked


def test_a_publisher_whose_node_is_not_named_yet_is_unverified_then_allowed() -> None:
    import time

    from dz_plant.ros.commander import REFRESH_S, UNKNOWN_NODE, NamedCommander
    graph = _Graph([_Info(UNKNOWN_NODE, '_NODE_NAMESPACE_UNKNOWN_', CTRL)])
    named = NamedCommander(graph, '/axis1/drive/command', '/axis1/controller')
    gate = CommandGate('motor', 500_000)
    gate.allowed = named.allows
    assert gate.is_foreign(CTRL, 0, 0.05)
    assert (gate.foreign, gate.unverified) == (0, 1)  # dropped, not called foreign
    asked = graph.asked
    assert gate.is_foreign(CTRL, 0, 0.05) and graph.asked == asked  # rate-limited
    graph.infos = [_Info('controller', '/axis1', CTRL)]
    time.sleep(REFRESH_S * 1.5)
    assert not gate.is_foreign(CTRL, 0, 0.05)
    assert named.gids == frozenset({CTRL})
    # A reset's gate keeps the rule.
    assert gate.restarted().allowed is not None
